"""The ecosystem's contracts, each tested with the real library: plain ids in spawned workers (SB3
SubprocVecEnv), raw returns in evaluate_policy under VecNormalize, Gymnasium's vector conventions (autoreset
modes, final_obs, get_attr / call), SB3 VecEnv options and attributes, NumPy info values, torchrl's
GymWrapper and info reader, and a non-editable install that finds its configs from any folder."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import magnav_gym  # noqa: F401
from magnav_gym.envs.magnav_env import MagNavEnv
from magnav_gym.envs.vector_env import MagNavVectorEnv
from magnav_gym.physics import REFERENCE_FIELDS
from magnav_gym.registration import TASKS

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
@pytest.mark.parametrize("start_method", [None, "spawn"])
def test_plain_id_works_in_sb3_subprocess_workers(start_method):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    kw = {} if start_method is None else {"start_method": start_method}
    venv = make_vec_env("MagNav-v0", n_envs=2, vec_env_cls=SubprocVecEnv, vec_env_kwargs=kw, seed=0)
    try:
        obs = venv.reset()
        obs, rew, done, info = venv.step(np.zeros((2, 2), np.float32))
        assert obs.shape == (2, 10) and np.isfinite(rew).all() and "cost" in info[0]
        assert venv.get_attr("spec")[0].id == "MagNav-v0"
    finally:
        venv.close()


def test_evaluate_policy_under_vecnormalize_reports_raw_returns():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecNormalize

    from magnav_gym.envs.sb3 import MagNavSB3VecEnv

    over = {"scenario.horizon": 1.0}
    venv = VecNormalize(MagNavSB3VecEnv(2, overrides=over, seed=0), norm_reward=True, training=True)

    class Zero:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros((len(obs), 2), np.float32), state

    mean, _ = evaluate_policy(Zero(), venv, n_eval_episodes=2, warn=True)
    # the same episodes without any wrapper: their raw returns
    raw = MagNavSB3VecEnv(2, overrides=over, seed=0)
    raw.reset()
    total = np.zeros(2)
    for _ in range(30):
        _, r, done, _ = raw.step(np.zeros((2, 2), np.float32))
        total += r
    assert mean == pytest.approx(total.mean(), rel=1e-5)  # not the normalised return
    assert abs(mean) > 100


def _single(n, seed, **kw):
    envs = [MagNavEnv(**kw) for _ in range(n)]
    return envs, np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(envs)])


def test_same_step_autoreset_equals_single_envs_and_gives_final_obs():
    n, over = 3, {"scenario.horizon": 0.4}  # 12 frames
    venv = gym.make_vec("MagNav-v0", num_envs=n, vectorization_mode="vector_entry_point", overrides=over,
                        autoreset_mode=AutoresetMode.SAME_STEP)
    assert venv.unwrapped.autoreset_mode == AutoresetMode.SAME_STEP
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    vo, _ = venv.reset(seed=5)
    envs, so = _single(n, 5, overrides=over)
    np.testing.assert_array_equal(vo, so)
    rng = np.random.default_rng(1)
    finals = 0
    for _ in range(30):
        a = rng.uniform(-0.3, 0.3, (n, 2)).astype(np.float32)
        vo, vr, vt, vtr, vi = venv.step(a)
        for i, e in enumerate(envs):
            o, r, t, tr, info = e.step(a[i])
            assert r == vr[i] and t == vt[i] and tr == vtr[i]
            if t or tr:
                finals += 1
                assert vi["_final_obs"][i]
                np.testing.assert_array_equal(vi["final_obs"][i], o)
                assert vi["final_info"]["metrics"]["Er"][i] == info["metrics"]["Er"]
                o, _ = e.reset()
            np.testing.assert_array_equal(vo[i], o)
    assert finals >= n


def test_disabled_autoreset_needs_explicit_resets_and_step_before_reset_refused():
    venv = MagNavVectorEnv(2, overrides={"scenario.horizon": 0.1}, autoreset_mode="Disabled")
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 2)))
    venv.reset(seed=0)
    for _ in range(3):
        _, _, term, trunc, _ = venv.step(np.zeros((2, 2)))
    assert (term | trunc).all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        venv.step(np.zeros((2, 2)))
    venv.reset(options={"reset_mask": [True, True]})
    venv.step(np.zeros((2, 2)))


def test_vector_get_attr_call_set_attr():
    venv = gym.make_vec("MagNav-v0", num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    perts = venv.get_attr("perturbation")
    assert len(perts) == 3 and perts[0] != perts[1]
    assert len(venv.get_attr("reference")) == 3
    assert venv.get_attr("layout")[0].names[0] == "x_cam"
    assert venv.call("episode_metrics")[0]["Er"].shape == (3,)
    venv.set_attr("note", "x")
    assert venv.get_attr("note") == ("x", "x", "x")
    with pytest.raises(AttributeError):
        venv.get_attr("no_such_thing")


def test_sb3_vecenv_options_attributes_and_monitor_contract():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.monitor import Monitor

    from magnav_gym.envs.sb3 import MagNavSB3VecEnv

    venv = MagNavSB3VecEnv(3, seed=0)
    venv.set_options({"x0": 0.004})
    venv.reset()
    assert np.allclose(venv.core.state[:, 0], 0.004)  # the options reached the reset
    venv.reset()
    assert np.allclose(venv.core.state[:, 0], 0.0)  # and only that one, as in DummyVecEnv
    assert venv.get_attr("perturbation", [1])[0] == venv.core.perturbation[1]
    assert venv.env_method("episode_metrics", indices=[0, 2])[0]["Er"].shape == (3,)
    assert venv.env_is_wrapped(Monitor) == [True, True, True]
    assert venv.env_is_wrapped(gym.Wrapper) == [False] * 3


def test_get_attr_spec_clocks_cost_budget_on_both_batched_envs():
    """Issue 25 §3.7: what SyncVectorEnv's get_attr gives (the oracle), the native vector env gives too; the SB3
    env built from a registered id carries its spec and cost budget."""
    pytest.importorskip("stable_baselines3")
    from magnav_gym.envs.sb3 import MagNavSB3VecEnv
    from magnav_gym.params import UserInputError

    sync = gym.vector.SyncVectorEnv([lambda: gym.make("MagNav-LowLoad-v0")] * 2)
    native = gym.make_vec("MagNav-LowLoad-v0", num_envs=2, vectorization_mode="vector_entry_point")
    for name in ("clocks", "cost_budget"):
        assert native.get_attr(name) == sync.get_attr(name), name
    assert native.get_attr("cost_budget") == (1.0, 1.0)
    s_spec, n_spec = sync.get_attr("spec")[0], native.get_attr("spec")[0]
    assert (n_spec.id, n_spec.kwargs, n_spec.max_episode_steps) == (s_spec.id, s_spec.kwargs, s_spec.max_episode_steps)
    assert native.spec.kwargs["num_envs"] == 2  # the vector env's own spec is unchanged
    assert gym.make(n_spec).unwrapped.config == sync.envs[0].unwrapped.config  # a sub-env's spec rebuilds it
    assert MagNavVectorEnv(2).get_attr("spec") == (None, None) and MagNavVectorEnv(2).get_attr("cost_budget") == (None, None)

    over = {"scenario.horizon": 0.5}
    sb3 = MagNavSB3VecEnv(3, env_id="MagNav-LowLoad-v0", overrides=over)
    single = gym.make("MagNav-LowLoad-v0", overrides=over)
    assert sb3.config == single.unwrapped.config
    assert sb3.get_attr("clocks") == [single.unwrapped.clocks] * 3 and sb3.get_attr("cost_budget") == [1.0] * 3
    spec = sb3.get_attr("spec", [1])[0]
    assert spec.id == "MagNav-LowLoad-v0" and gym.make(spec).unwrapped.config == sb3.config
    plain = MagNavSB3VecEnv(2)
    assert plain.get_attr("spec") == [None, None] and plain.get_attr("cost_budget") == [None, None]
    assert plain.env_method("clocks")[0]["substeps"] == single.unwrapped.clocks["substeps"]
    with pytest.raises(UserInputError, match="not both"):
        MagNavSB3VecEnv(1, "configs/env/mc.yaml", env_id="MagNav-v0")
    with pytest.raises(UserInputError, match="not a registered env"):
        MagNavSB3VecEnv(1, env_id="MagNav-v9")
    with pytest.raises(UserInputError, match="not a MagNav-v0-family task"):
        MagNavSB3VecEnv(1, env_id="CartPole-v1")


def test_sb3_batched_env_renders_each_env_as_the_single_env_does():
    pytest.importorskip("stable_baselines3")
    from magnav_gym.envs.sb3 import MagNavSB3VecEnv

    over = {"scenario.horizon": 0.5}
    venv = MagNavSB3VecEnv(2, overrides=over, seed=3, render_mode="rgb_array")
    assert venv.render_mode == "rgb_array" and venv.metadata["render_fps"] == 30
    singles = [MagNavEnv(overrides=over, render_mode="rgb_array") for _ in range(2)]
    venv.reset()
    for i, e in enumerate(singles):
        e.reset(seed=3 + i)
    a = np.array([[0.3, 0.5], [-0.2, 0.1]], np.float32)
    for _ in range(4):
        venv.step(a)
        for i, e in enumerate(singles):
            e.step(a[i])
    frames = venv.get_images()
    for f, e in zip(frames, singles):
        np.testing.assert_array_equal(f, e.render())  # the same plant, the same drawing
    tiled = venv.render()
    h, w, _ = frames[0].shape
    assert tiled.shape == (2 * h, w, 3) and np.array_equal(tiled[h:], frames[1])  # SB3's tile_images
    assert MagNavSB3VecEnv(1).get_images() == [None]


@pytest.mark.slow
def test_vec_video_recorder_records_the_batched_sb3_env(tmp_path):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("moviepy")
    imageio = pytest.importorskip("imageio")
    from stable_baselines3.common.vec_env import VecNormalize, VecVideoRecorder

    from magnav_gym.envs.sb3 import MagNavSB3VecEnv

    venv = VecNormalize(MagNavSB3VecEnv(2, overrides={"scenario.horizon": 0.3}, seed=0, render_mode="rgb_array"))
    rec = VecVideoRecorder(venv, str(tmp_path), record_video_trigger=lambda step: step == 0, video_length=12,
                           name_prefix="magnav")
    rec.reset()
    for _ in range(14):  # crosses an autoreset (9 frames per episode)
        rec.step(np.zeros((2, 2), np.float32))
    rec.close()
    (video,) = tmp_path.glob("magnav-step-0-to-step-12.mp4")
    frames = imageio.mimread(video, memtest=False)
    assert len(frames) >= 12 and frames[0].shape[:2] == (2 * 360, 640)  # SB3 keeps 13; the codec may drop one
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 0.1  # the scene moved


def test_info_values_are_numpy_scalars():
    env = gym.make("MagNav-v0")
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.zeros(2, np.float32))
    for k in ("cost", "normal_force", "normal_force_max", "x_ref", "reward/tracking"):
        assert isinstance(info[k], np.floating), k
    assert isinstance(info["regime"], np.integer) and isinstance(info["lost"], np.bool_)


def test_torchrl_gym_wrapper_and_info_reader():
    pytest.importorskip("torchrl")
    import torch
    from torchrl.data import Unbounded
    from torchrl.envs import GymWrapper
    from torchrl.envs.libs.gym import default_info_dict_reader, set_gym_backend

    with set_gym_backend("gymnasium"):
        env = GymWrapper(gym.make("MagNav-LowLoad-v0"))
        env.set_info_dict_reader(default_info_dict_reader(["cost", "normal_force"]))
        td = env.rollout(8)
        assert td["next", "cost"].shape == (8,) and td["next", "normal_force"].dtype == torch.float64
        for mode in (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED):
            venv = gym.make_vec("MagNav-v0", num_envs=2, vectorization_mode="vector_entry_point",
                                overrides={"scenario.horizon": 0.2}, autoreset_mode=mode)
            tv = GymWrapper(venv)
            tv.set_info_dict_reader(default_info_dict_reader(["cost"], spec=[Unbounded((2,), dtype=torch.float64)]))
            td = tv.rollout(15, break_when_any_done=False)
            assert td.batch_size == (2, 15) and td["next", "done"].sum() >= 4  # across autoresets


def test_reset_info_keys_are_step_info_keys():
    """Gymnasium's vector envs merge a sub-env's reset info into the step info at an autoreset, and torchrl
    fixes its info spec at the first reset: every reset key must come in every step (issue 25 §3.3)."""
    env = gym.make("MagNav-v0", overrides={"scenario.horizon": 0.1})
    _, r_info = env.reset(seed=0)
    _, _, _, _, s_info = env.step(np.zeros(2, np.float32))
    assert set(r_info) <= set(s_info) and "state" in r_info
    assert set(env.unwrapped.perturbation) == {d.param for d in env.unwrapped.config.randomization.perturbations}
    assert env.unwrapped.reference.shape == (len(REFERENCE_FIELDS),)
    venv = MagNavVectorEnv(2, overrides={"scenario.horizon": 0.1})
    _, vr = venv.reset(seed=0)
    _, _, _, _, vs = venv.step(np.zeros((2, 2)))
    assert set(vr) <= set(vs)


def test_torchrl_batched_gym_env_of_single_envs_runs_across_autoresets():
    """What torchrl's ``GymEnv("MagNav-v0", num_envs=n)`` builds (a Gymnasium vector env of single envs,
    same-step autoreset), in-process: the rollout crosses autoresets (KeyError 'perturbation' before)."""
    pytest.importorskip("torchrl")
    from torchrl.envs import GymWrapper
    from torchrl.envs.libs.gym import set_gym_backend

    def make():
        return gym.make("MagNav-v0", overrides={"scenario.horizon": 0.2})

    with set_gym_backend("gymnasium"):
        venv = gym.vector.SyncVectorEnv([make] * 2, autoreset_mode=AutoresetMode.SAME_STEP)
        td = GymWrapper(venv).rollout(15, break_when_any_done=False)
    assert td.batch_size == (2, 15) and td["next", "done"].sum() >= 4
    assert td["next", "cost"].shape == (2, 15) and td["next", "state"].shape[-1] == venv.envs[0].unwrapped.core.state.shape[1]


@pytest.mark.slow
def test_torchrl_gym_env_with_num_envs_rolls_past_the_first_autoreset():
    """The issue's reproduction (spawned workers), on a 1 s horizon so that 70 steps cross two autoresets."""
    pytest.importorskip("torchrl")
    from torchrl.envs import GymEnv

    env = GymEnv("MagNav-v0", num_envs=4, overrides={"scenario.horizon": 1.0})
    try:
        td = env.rollout(70, break_when_any_done=False)
    finally:
        env.close()
    assert td.batch_size == (4, 70) and td["next", "done"].sum() == 4 * 2


@pytest.mark.slow
def test_aggregates_agree_with_rliable():
    """Issue 25 §3.5: experiments.aggregate against rliable itself (the `rliable` extra, in `dev`; rliable 1.2
    needs arch 7, which imports only with pandas < 3): the IQM and the probability of improvement exactly, the
    stratified-bootstrap CI to Monte Carlo error (two generators, 4000 resamples each)."""
    rly = pytest.importorskip("rliable.library")
    from rliable import metrics

    from magnav_gym.experiments.aggregate import iqm, probability_of_improvement, stratified_bootstrap_ci

    rng = np.random.default_rng(3)
    s = rng.normal(50.0, 20.0, (10, 5)) + 10.0 * np.arange(5)  # (runs, tasks) normalised scores
    assert iqm(s) == pytest.approx(metrics.aggregate_iqm(s), rel=1e-12)
    pt, ci = rly.get_interval_estimates({"x": s}, lambda m: np.array([metrics.aggregate_iqm(m)]), reps=4000)
    est, lo, hi = stratified_bootstrap_ci(s, reps=4000, seed=1)
    width = hi - lo
    assert est == pytest.approx(float(pt["x"][0]), rel=1e-12)
    assert abs(lo - ci["x"][0, 0]) < 0.08 * width and abs(hi - ci["x"][1, 0]) < 0.08 * width
    # P(X improves on Y) for a lower-is-better metric: rliable's (higher is better) on the negated scores, per
    # task over runs; here each run of X has one trial per task and Y's trials are the baseline's runs
    x = np.round(rng.normal(1.0, 0.3, (6, 4)), 1)  # rounded: ties, which both count 1/2
    y = np.round(rng.normal(1.2, 0.3, (9, 4)), 1)
    ours = probability_of_improvement([[x[i, j:j + 1] for j in range(4)] for i in range(6)],
                                      [y[:, j] for j in range(4)], reps=10)[0]
    assert ours == pytest.approx(metrics.probability_of_improvement(-x, -y), rel=1e-12)


def test_registered_tasks_have_horizon_consistent_limits_and_metrics_at_their_end():
    from magnav_gym.config import make_config

    for env_id, (cfg_path, steps) in TASKS.items():
        cfg = make_config(cfg_path)
        frames = int(np.ceil(cfg.scenario.horizon / cfg.plant.control_period - 1e-9))
        assert steps == frames == gym.spec(env_id).max_episode_steps, env_id
    # a horizon longer than the registered limit: a warning, and the metrics where TimeLimit cuts
    env = gym.make("MagNav-v0", overrides={"scenario.horizon": 20.0})
    with pytest.warns(UserWarning, match="max_episode_steps=600"):
        env.reset(seed=0)
    for k in range(360):
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert trunc and info["metrics"]["T"] == pytest.approx(12.0)
    env = gym.make("MagNav-v0", overrides={"scenario.horizon": 20.0}, max_episode_steps=600)
    env.reset(seed=0)
    for k in range(600):
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert trunc and info["metrics"]["T"] == pytest.approx(20.0)
    env = gym.make("MagNav-Bench-v0")  # the bench reference runs its 20.3 s
    env.reset(seed=0)
    n, done = 0, False
    while not done:
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        n, done = n + 1, term or trunc
    assert n == 609 and info["metrics"]["T"] == pytest.approx(20.3)


@pytest.mark.slow
def test_non_editable_install_finds_its_configs_and_registers_from_any_folder(tmp_path):
    """pip install (no editable mode) into a folder, then use it from an unrelated cwd, without the source
    tree on the path: the shipped configs, the agent hyperparameters and the env ids are found."""
    target = tmp_path / "site"
    res = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                          "--target", str(target), str(ROOT)], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    assert (target / "magnav_gym_autoregister.pth").is_file()
    deps = sysconfig.get_paths()["purelib"]
    code = f"""
import sys, site
sys.path[:] = [p for p in sys.path if 'site-packages' not in p]
site.addsitedir({str(target)!r})      # processes the installed .pth (the env-id hook)
sys.path.append({deps!r})             # the dependencies, without this checkout's editable finder
import gymnasium as gym
assert 'MagNav-Bench-v0' in gym.registry, 'ids not registered by importing gymnasium'
import magnav_gym
assert magnav_gym.__file__.startswith({str(target)!r}), magnav_gym.__file__
from magnav_gym.config import make_config
cfg = make_config('configs/env/train_general.yaml')
from magnav_gym.experiments.benchmark import load_suite
assert len(load_suite().tasks) >= 8
from magnav_agents.train import load_hyperparams
assert load_hyperparams('ppo')['n_envs'] > 0
print('ok')
"""
    env = dict(os.environ, PYTHONNOUSERSITE="1")
    res = subprocess.run([sys.executable, "-S", "-c", code], capture_output=True, text=True, timeout=300,
                         cwd=tmp_path, env=env)
    assert res.returncode == 0 and "ok" in res.stdout, res.stdout[-2000:] + res.stderr[-3000:]


@pytest.mark.slow
def test_the_autoregistration_hook_survives_a_find_spec_probe(tmp_path):
    """torchrl probes ``importlib.util.find_spec("gymnasium")`` at import; the hook used to remove itself on that
    probe, so the import that followed registered nothing (NameNotFound for every MagNav id in torchrl's GymEnv
    and ParallelEnv workers). A fresh interpreter, from a folder outside the checkout, probes twice, then imports."""
    code = ("import importlib.util\n"
            "importlib.util.find_spec('gymnasium'); importlib.util.find_spec('gymnasium')\n"
            "import gymnasium as gym\n"
            "assert 'MagNav-v0' in gym.registry and 'MagNav-Bench-v0' in gym.registry\n"
            "import sys, _magnav_gym_hook\n"
            "assert not any(isinstance(f, _magnav_gym_hook._Finder) for f in sys.meta_path)  # one shot\n"
            "print('ok')\n")
    env = {k: v for k, v in os.environ.items() if k != "MAGNAV_GYM_NO_AUTOREGISTER"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path,
                         env=env)
    assert res.returncode == 0 and "ok" in res.stdout, res.stdout[-2000:] + res.stderr[-3000:]
