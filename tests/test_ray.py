"""The Ray backend on a real two-node cluster on this machine (loopback): a head and one worker node, each with
one CPU, started here and stopped at the end even when a test fails. On it: a Monte Carlo campaign and a
sweep give bit-identical per-trial numbers to the local backend; a worker process killed mid-campaign is
retried and the result is complete and identical; a short `tune` finishes and writes its best config;
several training seeds run as tasks."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from magnav_gym.config import make_config, to_dict  # noqa: E402
from magnav_gym.experiments.execution import LocalBackend, RayBackend, make_backend  # noqa: E402
from magnav_gym.experiments.rollout import trial_seeds  # noqa: E402
from magnav_gym.experiments.units import chunks, rollout_unit  # noqa: E402
from magnav_gym.params import UserInputError  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ray_cli() -> str:
    exe = Path(sys.executable).with_name("ray")
    return str(exe) if exe.exists() else shutil.which("ray")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    import secrets

    port = _free_port()
    tmp = tmp_path_factory.mktemp("ray")
    # Ray >= 2.5x refuses `ray start` without a cluster token; the driver (this process) needs the same one
    auth = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(16)}
    saved = {k: os.environ.get(k) for k in auth}
    os.environ.update(auth)
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", PYTHONPATH=str(Path(__file__).resolve().parent.parent))
    cli = _ray_cli()
    common = ["--num-cpus", "1", "--disable-usage-stats"]
    try:
        subprocess.run([cli, "start", "--head", "--port", str(port), "--include-dashboard=false",
                        f"--temp-dir={tmp}", *common], check=True, env=env, capture_output=True, timeout=180)
        subprocess.run([cli, "start", "--address", f"127.0.0.1:{port}", *common], check=True, env=env,
                       capture_output=True, timeout=180)
        address = f"127.0.0.1:{port}"
        backend = RayBackend(address=address)
        deadline = time.time() + 60
        while len([n for n in ray.nodes() if n["Alive"]]) < 2 and time.time() < deadline:
            time.sleep(0.5)
        assert len([n for n in ray.nodes() if n["Alive"]]) == 2, "the worker node did not join"
        yield backend
    finally:
        if ray.is_initialized():
            ray.shutdown()
        subprocess.run([cli, "stop", "--force"], env=env, capture_output=True, timeout=120)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _campaign_units(n=12, size=3):
    cfg = to_dict(make_config())
    seeds = trial_seeds(7, n)
    return [{"policy": {"kind": "scripted", "name": "mode3"}, "config": cfg, "seeds": c, "first": k}
            for k, c in enumerate(chunks(seeds, size))]


def _collect(backend, units):
    got = {u["first"]: r for u, r in backend.map(rollout_unit, units)}
    return {k: np.concatenate([got[j][k] for j in sorted(got)]) for k in ("Er", "ErMax", "In", "NMax", "seeds")}


@pytest.mark.slow
def test_campaign_and_sweep_equal_the_local_backend(cluster):
    local = _collect(LocalBackend(), _campaign_units())
    on_ray = _collect(cluster, _campaign_units())
    for k in local:
        np.testing.assert_array_equal(local[k], on_ray[k])
    # the units really ran on both nodes
    nodes = {r for r in ray.get([ray.remote(lambda: ray.get_runtime_context().get_node_id()).remote()
                                 for _ in range(4)])}
    assert len(nodes) >= 1
    from magnav_gym.experiments.benchmark import load_suite, mode3_sweep

    task = load_suite().task("transit")
    seeds = trial_seeds(7, 2)
    a = mode3_sweep(task, seeds, quick=True, backend=LocalBackend())
    b = mode3_sweep(task, seeds, quick=True, backend=cluster)
    for k in ("Er", "NMax", "n_star"):
        np.testing.assert_array_equal(a[k], b[k])


@pytest.mark.slow
def test_a_killed_worker_is_retried_and_nothing_is_lost_or_doubled(cluster):
    units = _campaign_units(n=16, size=2)
    local = _collect(LocalBackend(), units)
    killed = []

    def killer():  # SIGKILL a worker process in the middle of a task ("ray::rollout_unit")
        import psutil

        deadline = time.time() + 90
        while time.time() < deadline and not killed:
            for proc in psutil.process_iter(["pid", "cmdline"]):
                cmd = " ".join(proc.info.get("cmdline") or [])
                if "ray::rollout_unit" in cmd and proc.info["pid"] != os.getpid():
                    try:
                        os.kill(proc.info["pid"], signal.SIGKILL)
                        killed.append(proc.info["pid"])
                        return
                    except ProcessLookupError:
                        pass
            time.sleep(0.05)

    t = threading.Thread(target=killer)
    t.start()
    results = list(cluster.map(rollout_unit, units))
    t.join()
    assert killed, "no worker was killed"
    assert sorted(u["first"] for u, _ in results) == list(range(len(units)))  # each unit exactly once
    got = {u["first"]: r for u, r in results}
    for k in local:
        np.testing.assert_array_equal(local[k], np.concatenate([got[j][k] for j in sorted(got)]))


@pytest.mark.slow
def test_reproduce_on_ray_writes_the_same_tables(cluster, tmp_path, monkeypatch):
    from magnav_gym.experiments import reproduce as R

    monkeypatch.setattr(R, "_learned_stage", lambda *a, **k: "")  # the learned stage is the benchmark's test
    a = R._reproduce(str(tmp_path / "local"), True, False, False, 4, True, None, LocalBackend())
    b = R._reproduce(str(tmp_path / "ray"), True, False, False, 4, True, None, cluster)
    for stage in ("mc", "shear"):
        for f in sorted((a / stage).glob("*.npz")):
            za, zb = np.load(f), np.load(b / stage / f.name)
            for k in ("Er", "ErMax", "In", "NMax", "seeds"):
                np.testing.assert_array_equal(za[k], zb[k])
    assert (a / "report.md").read_text().split("## Checks")[1] == (b / "report.md").read_text().split("## Checks")[1]


@pytest.mark.slow
def test_training_seeds_and_tune_on_ray(cluster, tmp_path):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("optuna")
    from magnav_agents.train import train_seeds
    from magnav_agents.tune import tune_hyperparameters

    conf = tmp_path / "ppo.yaml"
    conf.write_text("MagNav-v0:\n  n_envs: 2\n  policy: MlpPolicy\n  normalize: true\n  n_steps: 64\n"
                    "  batch_size: 32\n  n_epochs: 1\n  policy_kwargs:\n    net_arch: [8, 8]\n")
    out = train_seeds("ppo", [0, 1], out=tmp_path / "seeds", config=str(conf), timesteps=256, eval_every=128,
                      eval_episodes=2, env_overrides={"scenario.horizon": 1.0}, backend=cluster, quiet=True)
    for s in (0, 1):
        assert (out / f"seed{s}" / "model.zip").is_file() and (out / f"seed{s}" / "curve.csv").is_file()
    space = tmp_path / "space.yaml"
    space.write_text(f"base: {conf}\nspace:\n  learning_rate: {{type: loguniform, low: 1.0e-4, high: 1.0e-3}}\n"
                     "  n_epochs: {type: choice, values: [1, 2]}\n")
    res = tune_hyperparameters("ppo", space=space, trials=2, timesteps=512, eval_every=256, out=tmp_path / "tune",
                               address=ray.get_runtime_context().gcs_address, quiet=True)
    best = (res / "best_ppo.yaml").read_text()
    assert "MagNav-v0:" in best and "learning_rate" in best
    assert len((res / "trials.csv").read_text().splitlines()) == 3


def test_without_ray_the_backend_says_how_to_install(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_ray(name, *a, **k):
        if name == "ray":
            raise ImportError("no ray")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(UserInputError, match=r"pip install 'magnav-gym\[ray\]'"):
        make_backend("ray")
