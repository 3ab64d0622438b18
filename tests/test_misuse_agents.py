"""Issue 26, the agents' part: misuse of train, tune, ship and of policy files never loses work or gives a
silently wrong result. Each test is one reproduction of the issue (it failed on the code before the fix)."""

from __future__ import annotations

import hashlib
import json
import shutil
import zipfile
from pathlib import Path

import pytest
from tiny_configs import PPO_YAML, SAC_YAML

pytest.importorskip("stable_baselines3")

import magnav_agents.train as T  # noqa: E402
from magnav_agents.factory import load_agent  # noqa: E402
from magnav_gym.config import ConfigError  # noqa: E402
from magnav_gym.params import UserInputError  # noqa: E402

SHORT = {"scenario.horizon": 1.0}
SHIPPED = Path(T.__file__).resolve().parent / "policies" / "ppo" / "seeds" / "seed0"


def _sha(p: Path) -> str:
    return hashlib.sha1(p.read_bytes()).hexdigest()


def _policy_copy(dst: Path, drop=()) -> Path:
    """A copy of a shipped PPO seed (model, statistics, env records), without the files in ``drop``."""
    dst.mkdir(parents=True)
    for f in SHIPPED.iterdir():
        if f.name not in drop:
            shutil.copy(f, dst / f.name)
    return dst


def _rewrite_json(path: Path, **changes) -> None:
    d = json.loads(path.read_text())
    d.update(changes)
    path.write_text(json.dumps(d))


def _rewrite_zip_data(src: Path, dst: Path, **changes) -> None:
    with zipfile.ZipFile(src) as zin:
        data = {**json.loads(zin.read("data")), **changes}
        items = [(i, json.dumps(data).encode() if i.filename == "data" else zin.read(i.filename))
                 for i in zin.infolist()]
    with zipfile.ZipFile(dst, "w") as zout:
        for item, blob in items:
            zout.writestr(item, blob)


# ------------------------------------------------------------------ 4. the interface a policy was trained in
@pytest.mark.parametrize("change, match", [
    ({"var": [-1.0] * 16}, "negative"),
    ({"clip_obs": -1.0}, "clip_obs"),
    ({"clip_obs": 0.0}, "clip_obs"),
    ({"mean": [float("nan")] * 16}, "non-finite"),
    ({"epsilon": float("inf")}, "epsilon"),
    ({"mean": [0.0] * 10, "var": [1.0] * 10}, "10 observations.*takes 16"),
    ({"mean": [0.0] * 16, "var": [1.0] * 15}, "shapes"),
])
def test_invalid_statistics_are_refused_naming_the_file(tmp_path, change, match):
    run = _policy_copy(tmp_path / "p")
    _rewrite_json(run / "vecnormalize.json", **change)
    with pytest.raises(UserInputError, match=f"vecnormalize.json: invalid normalisation statistics: .*{match}"):
        load_agent(run / "model.zip")


def test_a_policy_trained_with_normalisation_needs_its_statistics(tmp_path):
    run = _policy_copy(tmp_path / "p", drop=("vecnormalize.json",))
    with pytest.raises(FileNotFoundError, match="vecnormalize.json not found.*trained under observation normal"):
        load_agent(run / "model.zip")


def test_magnav_evaluate_names_the_missing_env_record_not_the_shapes(tmp_path, capsys):
    from magnav_gym.cli import main

    run = _policy_copy(tmp_path / "p", drop=("env.yaml", "run.yaml"))
    rc = main(["evaluate", "--policy", str(run / "model.zip"), "--episodes", "1", "--out", str(tmp_path / "ev")])
    err = capsys.readouterr().err
    assert rc == 2 and "no env.yaml or run.yaml" in err and "copy back the run.yaml" in err
    assert "shape" not in err and not (tmp_path / "ev").exists()


def test_magnav_evaluate_refuses_a_model_without_its_statistics(tmp_path, capsys):
    from magnav_gym.cli import main

    run = _policy_copy(tmp_path / "p", drop=("vecnormalize.json",))
    rc = main(["evaluate", "--policy", str(run / "model.zip"), "--episodes", "1", "--out", str(tmp_path / "ev")])
    assert rc == 2 and "vecnormalize.json not found" in capsys.readouterr().err


@pytest.mark.parametrize("net_arch, match", [
    ([-5, 16], "net_arch width = -5"),
    ([16, True], "net_arch width = True"),
    (["128", 128], "net_arch width = '128'"),
    ({"pi": [128], "vf": [0]}, "net_arch width = 0"),
    ([2**40], r"net_arch width = 1099511627776 \(needs an integer in 1..65536\)"),
    ([4096, 4096], "at least .* parameters, more than the .* its weights hold"),  # far more than the file
    ("wide", "neither a list"),
])
def test_a_policy_file_cannot_ask_for_an_absurd_network(tmp_path, net_arch, match):
    run = _policy_copy(tmp_path / "p")
    with zipfile.ZipFile(SHIPPED / "model.zip") as zf:
        kwargs = json.loads(zf.read("data"))["policy_kwargs"]
    _rewrite_zip_data(SHIPPED / "model.zip", run / "model.zip", policy_kwargs={**kwargs, "net_arch": net_arch})
    with pytest.raises(UserInputError, match=match):
        load_agent(run / "model.zip")


def test_the_size_of_a_policy_files_weights_is_bounded_before_they_are_read(tmp_path, monkeypatch):
    import magnav_agents.factory as F

    run = _policy_copy(tmp_path / "p")
    monkeypatch.setattr(F, "MAX_WEIGHTS_BYTES", 1000)
    with pytest.raises(UserInputError, match="policy.pth inflates to .* bytes"):
        load_agent(run / "model.zip")


def test_a_mismatched_interface_is_refused_even_from_env_yaml(tmp_path):
    """The shipped layout (env.yaml beside the model) is checked too, not only run.yaml."""
    from magnav_gym.config import make_config

    run = _policy_copy(tmp_path / "p", drop=("run.yaml",))
    cfg = make_config(run / "env.yaml", overrides={"action.mode": "absolute"})
    with pytest.raises(UserInputError, match="trained with action"):
        load_agent(run / "model.zip", cfg)


# ------------------------------------------------------------------ 8. budgets below one update
def test_timesteps_below_one_ppo_rollout_are_refused_with_the_minimum(tmp_path):
    (tmp_path / "ppo.yaml").write_text(PPO_YAML)  # n_steps 64 x n_envs 2
    with pytest.raises(ConfigError, match=r"--timesteps 64: below one PPO update .*64 x n_envs 2 = 128.*"
                                          r"pass --timesteps 128 or more"):
        T.train("ppo", config=tmp_path / "ppo.yaml", out=tmp_path / "run", timesteps=64, env_overrides=SHORT,
                eval_every=0, progress=False, quiet=True)
    assert not (tmp_path / "run").exists()


def test_timesteps_before_sacs_first_update_are_refused(tmp_path):
    (tmp_path / "sac.yaml").write_text(SAC_YAML)  # learning_starts 100, n_envs 2: first update after 102
    with pytest.raises(ConfigError, match="below one SAC update.*learning_starts is 100.*pass --timesteps 102"):
        T.train("sac", config=tmp_path / "sac.yaml", out=tmp_path / "run", timesteps=100, env_overrides=SHORT,
                eval_every=0, progress=False, quiet=True)
    assert not (tmp_path / "run").exists()


def test_magnav_train_refuses_a_budget_below_one_rollout(tmp_path, capsys):
    from magnav_gym.cli import main

    rc = main(["train", "--algo", "ppo", "--n-envs", "4", "--timesteps", "64", "--out", str(tmp_path / "r")])
    assert rc == 2 and "pass --timesteps 1024 or more" in capsys.readouterr().err  # n_steps 256 x 4
    assert not (tmp_path / "r").exists()


def test_tune_refuses_to_score_trials_before_their_first_update(tmp_path, monkeypatch):
    """With PPO's recipe (8192 env steps per rollout) an evaluation every 4096 steps scores the untrained
    policy, the same for every trial; refused before Ray starts."""
    import magnav_gym.experiments.execution as E
    from magnav_agents.tune import tune_hyperparameters

    def no_ray(*a, **k):
        raise AssertionError("Ray was started")

    monkeypatch.setattr(E, "RayBackend", no_ray)
    with pytest.raises(UserInputError, match="--eval-every 4096: a trial would be scored before its first update"
                                             ".*8192"):
        tune_hyperparameters("ppo", trials=2, timesteps=8192, eval_every=4096, out=tmp_path / "t", quiet=True)
    space = tmp_path / "space.yaml"
    space.write_text("base: configs/agents/sac.yaml\nspace:\n  learning_starts: {type: int, low: 100, high: 5000}\n")
    with pytest.raises(UserInputError, match="largest learning_starts.*5024"):  # 5000 -> the next multiple of 32
        tune_hyperparameters("sac", space=space, trials=2, timesteps=8192, eval_every=5000, out=tmp_path / "t",
                             quiet=True)
    assert not (tmp_path / "t").exists()


# ------------------------------------------------------------------ 6. ship deletes only what it wrote
def _seeds_run(root: Path, seeds=(0,)) -> Path:
    """A `magnav train --seeds` folder made of copies of a shipped seed (scoring is stubbed in these tests)."""
    for s in seeds:
        _policy_copy(root / f"seed{s}", drop=("env.yaml",))
    (root / "recipe.json").write_text(json.dumps({"algo": "ppo", "seeds": list(seeds)}))
    return root


@pytest.fixture()
def no_scoring(monkeypatch):
    import magnav_agents.ship as S

    monkeypatch.setattr(S, "selection_score", lambda model, episodes=0: 0.0)
    return S


def test_ship_refuses_a_non_empty_destination_it_did_not_write(tmp_path, no_scoring, capsys):
    run = _seeds_run(tmp_path / "run")
    dest = tmp_path / "dest"
    (dest / "seeds" / "seed7").mkdir(parents=True)
    (dest / "seeds" / "seed7" / "mine.txt").write_text("not ship's")
    for extra in ([], ["--replace"]):
        assert no_scoring.main([str(run), "x", "--dest", str(dest), *extra]) == 2
        assert "holds no shipped recipe" in capsys.readouterr().err
        assert (dest / "seeds" / "seed7" / "mine.txt").read_text() == "not ship's"
    assert not (dest / "recipe.json").exists()


def test_ship_replace_removes_only_the_old_recipes_seeds(tmp_path, no_scoring):
    run = _seeds_run(tmp_path / "run", seeds=(0,))
    dest = tmp_path / "dest"
    no_scoring.ship(_seeds_run(tmp_path / "old", seeds=(0, 5)), "x", dest)
    (dest / "seeds" / "seed9").mkdir()
    (dest / "seeds" / "seed9" / "mine.txt").write_text("not ship's")
    (dest / "seeds" / "seed5" / "notes.md").write_text("mine too")
    no_scoring.ship(run, "x", dest, replace=True)
    assert json.loads((dest / "recipe.json").read_text())["seeds"] == [0]
    assert (dest / "seeds" / "seed9" / "mine.txt").is_file()  # never shipped: left alone
    assert sorted(p.name for p in (dest / "seeds" / "seed5").iterdir()) == ["notes.md"]  # ship's files gone
    assert (dest / "seeds" / "seed0" / "env.yaml").is_file()


# ------------------------------------------------------------------ 7. train --seeds into a foreign folder
def test_train_seeds_refuses_a_non_empty_folder_that_is_not_a_multi_seed_run(tmp_path):
    (tmp_path / "ppo.yaml").write_text(PPO_YAML)
    out = tmp_path / "d"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not a multi-seed run"):
        T.train_seeds("ppo", [0, 1], out=out, config=tmp_path / "ppo.yaml", timesteps=128, env_overrides=SHORT,
                      eval_every=0, progress=False, quiet=True)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


# ------------------------------------------------------------------ slow: a tiny trained PPO (one seed)
@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    """`magnav train --seeds 0` of the tiny PPO for 256 env steps with checkpoints every 128: seeds/seed0 is
    also a single run (model.zip at 256 steps, ckpt_128 and ckpt_256). Tests work on copies."""
    d = tmp_path_factory.mktemp("tiny")
    (d / "ppo.yaml").write_text(PPO_YAML)
    kw = dict(config=d / "ppo.yaml", timesteps=256, env_overrides=SHORT, checkpoint_every=128, eval_every=0,
              progress=False)
    T.train_seeds("ppo", [0], out=d / "seeds", quiet=True, **kw)
    return d, kw


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


@pytest.mark.slow
def test_resume_of_a_finished_run_says_so_and_keeps_its_model(tiny, tmp_path, capsys):
    d, kw = tiny
    run = _copy(d / "seeds" / "seed0", tmp_path / "r")
    shutil.rmtree(run / "checkpoints")  # the case: a run shorter than --checkpoint-every
    before = {f: _sha(run / f) for f in ("model.zip", "vecnormalize.json", "train.json", "run.yaml")}
    T.train("ppo", out=run, resume=True, **kw)
    assert "is finished (256 env steps, --timesteps 256)" in capsys.readouterr().out
    assert {f: _sha(run / f) for f in before} == before and not (run / "checkpoints").exists()


@pytest.mark.slow
def test_resume_of_a_finished_run_with_a_larger_budget_trains_on_from_its_model(tiny, tmp_path):
    d, kw = tiny
    run = _copy(d / "seeds" / "seed0", tmp_path / "r")
    shutil.rmtree(run / "checkpoints")
    T.train("ppo", out=run, resume=True, quiet=True, **{**kw, "timesteps": 384})
    rec = json.loads((run / "train.json").read_text())
    assert rec["runs"][-1]["from_checkpoint"] == "model.zip" and rec["runs"][-1]["env_steps"] == 128
    assert rec["total_timesteps"] == 384 and rec["timesteps"] == 384


@pytest.mark.slow
def test_checkpoints_keep_their_spacing_after_a_resume(tiny, tmp_path):
    d, kw = tiny
    run = _copy(d / "seeds" / "seed0", tmp_path / "r")
    (run / "model.zip").unlink()  # interrupted after its last checkpoint: resume from ckpt_256
    T.train("ppo", out=run, resume=True, quiet=True, **{**kw, "timesteps": 768})
    steps = [int(p.stem.split("_")[1]) for p in T.checkpoints(run / "checkpoints")]
    assert steps == [768, 640, 512, 384, 256]
    assert json.loads((run / "train.json").read_text())["runs"][-1]["from_checkpoint"] == "ckpt_256_steps.zip"


@pytest.mark.slow
def test_evaluations_keep_their_spacing_after_a_resume(tiny, tmp_path):
    d, kw = tiny
    run = _copy(d / "seeds" / "seed0", tmp_path / "r")
    (run / "model.zip").unlink()
    T.train("ppo", out=run, resume=True, quiet=True, **{**kw, "timesteps": 512, "eval_every": 128},
            eval_episodes=1)
    rows = (run / "curve.csv").read_text().splitlines()[1:]
    assert [int(float(r.split(",")[0])) for r in rows] == [384, 512]


@pytest.mark.slow
def test_a_trained_run_without_its_run_yaml_is_not_evaluated_in_the_default_env(tiny, tmp_path):
    """The tiny PPO was trained in MagNav-v0's default interface, so the default env fits its shapes: only the
    missing record can stop a silent evaluation."""
    from magnav_gym.experiments.evaluate import evaluate

    d, _ = tiny
    run = _copy(d / "seeds" / "seed0", tmp_path / "r")
    (run / "run.yaml").unlink()
    with pytest.raises(FileNotFoundError, match="no env.yaml or run.yaml beside model.zip"):
        evaluate(str(run / "model.zip"), episodes=1, overrides=SHORT, progress=False, quiet=True)


@pytest.mark.slow
def test_train_seeds_refuses_finished_seeds_of_other_settings(tiny, tmp_path):
    d, kw = tiny
    out = _copy(d / "seeds", tmp_path / "seeds")
    other = tmp_path / "other.yaml"
    other.write_text(PPO_YAML.replace("n_epochs: 1", "n_epochs: 2"))
    with pytest.raises(ConfigError, match="hyperparameters.n_epochs: 1 -> 2"):
        T.train_seeds("ppo", [0, 1], out=out, quiet=True, **{**kw, "config": other})
    with pytest.raises(ConfigError, match=r"env.scenario.horizon: 1.0 -> 2.0"):
        T.train_seeds("ppo", [0, 1], out=out, quiet=True, **{**kw, "env_overrides": {"scenario.horizon": 2.0}})
    with pytest.raises(ConfigError, match="timesteps: 256 -> 384"):
        T.train_seeds("ppo", [0, 1], out=out, quiet=True, **{**kw, "timesteps": 384})
    assert not (out / "seed1").exists()
    # the same settings: the finished seed is kept, nothing retrained
    before = _sha(out / "seed0" / "model.zip")
    T.train_seeds("ppo", [0], out=out, quiet=True, **kw)
    assert _sha(out / "seed0" / "model.zip") == before


@pytest.mark.slow
def test_train_seeds_checks_each_seed_of_a_folder_without_its_settings_file(tiny, tmp_path):
    """A multi-seed folder from before train_seeds.json: every seed's own record is compared, the trained
    step count standing in for the --timesteps it was asked for."""
    d, kw = tiny
    out = _copy(d / "seeds", tmp_path / "seeds")
    (out / "train_seeds.json").unlink(missing_ok=True)
    rec = json.loads((out / "seed0" / "train.json").read_text())
    rec.pop("timesteps", None)
    (out / "seed0" / "train.json").write_text(json.dumps(rec))
    with pytest.raises(ConfigError, match="seed 0 in .* was trained for 256 env steps, not --timesteps 384"):
        T.train_seeds("ppo", [0, 1], out=out, quiet=True, **{**kw, "timesteps": 384})
    other = tmp_path / "other.yaml"
    other.write_text(PPO_YAML.replace("n_epochs: 1", "n_epochs: 2"))
    with pytest.raises(ConfigError, match="seed 0 in .* other settings .*n_epochs"):
        T.train_seeds("ppo", [0, 1], out=out, quiet=True, **{**kw, "config": other})
    assert not (out / "seed1").exists()


# ------------------------------------------------------------------ the one output rule in train and tune
def test_train_claims_its_folder_and_refuses_a_non_empty_one_without_touching_it(tmp_path):
    """train goes through fileio.output_dir: a non-empty --out is refused (advising --resume, the flag train has,
    never --overwrite, which it lacks) with its files left as they were."""
    conf = tmp_path / "ppo.yaml"
    conf.write_text(PPO_YAML)
    out = tmp_path / "taken"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="--resume") as err:
        T.train("ppo", config=conf, out=out, timesteps=128, env_overrides=SHORT, progress=False, quiet=True)
    assert "--overwrite" not in str(err.value)
    assert [p.name for p in out.iterdir()] == ["notes.txt"] and (out / "notes.txt").read_text() == "mine"


def test_tune_refuses_a_non_empty_folder_without_advising_a_flag_it_lacks(tmp_path):
    pytest.importorskip("ray")
    from magnav_agents.tune import tune_hyperparameters

    out = tmp_path / "t"
    out.mkdir()
    (out / "x").write_text("x")
    with pytest.raises(FileExistsError, match="another --out") as err:
        tune_hyperparameters("ppo", trials=1, timesteps=20_000, eval_every=10_000, out=str(out), quiet=True)
    assert "--overwrite" not in str(err.value) and "--resume" not in str(err.value)
    assert [p.name for p in out.iterdir()] == ["x"]


# ------------------------------------------------------------------ issue 25 §5: policy files and tune configs
def _evaluate_one_line(capsys, run: Path, tmp_path: Path, match: str, extra=()) -> str:
    from magnav_gym.cli import main

    rc = main(["evaluate", "--policy", str(run / "model.zip"), "--episodes", "1", "--out", str(tmp_path / "ev"),
               *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("magnav: error:"), err
    assert match in err[0], err[0]
    assert not (tmp_path / "ev").exists()
    return err[0]


def test_magnav_evaluate_refuses_negative_variances_in_one_line(tmp_path, capsys):
    """Was a torch Normal ValueError at the first step."""
    run = _policy_copy(tmp_path / "p")
    _rewrite_json(run / "vecnormalize.json", var=[-1.0] * 16)
    _evaluate_one_line(capsys, run, tmp_path, "invalid normalisation statistics: var has negative entries")


def test_pickled_statistics_are_checked_like_json_ones(tmp_path, capsys):
    """--allow-pickle statistics went unchecked: a negative variance reached the policy."""
    import pickle
    import types

    import numpy as np

    run = _policy_copy(tmp_path / "p", drop=("vecnormalize.json",))
    vn = types.SimpleNamespace(norm_obs=True, clip_obs=10.0, epsilon=1e-8,
                               obs_rms=types.SimpleNamespace(mean=np.zeros(16), var=-np.ones(16)))
    (run / "vecnormalize.pkl").write_bytes(pickle.dumps(vn))
    _evaluate_one_line(capsys, run, tmp_path, "vecnormalize.pkl: invalid normalisation statistics: var has negative",
                       extra=("--allow-pickle",))
    from magnav_agents.factory import _statistics

    vn.obs_rms.var = np.ones(16)
    (run / "vecnormalize.pkl").write_bytes(pickle.dumps(vn))
    stats, clip, eps = _statistics(run / "model.zip", 16, allow_pickle=True)  # valid pickled statistics still load
    assert stats.var.tolist() == [1.0] * 16 and (clip, eps) == (10.0, 1e-8)


@pytest.mark.parametrize("net_arch, match", [
    ([-5, 16], "net_arch width = -5"),  # was RuntimeError from torch
    ([2**40], "net_arch width = 1099511627776 (needs an integer in 1..65536)"),  # asked torch for 16 TB
])
def test_magnav_evaluate_refuses_an_absurd_network_in_one_line(net_arch, match, tmp_path, capsys):
    run = _policy_copy(tmp_path / "p")
    with zipfile.ZipFile(SHIPPED / "model.zip") as zf:
        kwargs = json.loads(zf.read("data"))["policy_kwargs"]
    _rewrite_zip_data(SHIPPED / "model.zip", run / "model.zip", policy_kwargs={**kwargs, "net_arch": net_arch})
    _evaluate_one_line(capsys, run, tmp_path, match)


def _rewrite_zip_member(src: Path, dst: Path, name: str, blob: bytes) -> None:
    with zipfile.ZipFile(src) as zin:
        items = [(i, blob if i.filename == name else zin.read(i.filename)) for i in zin.infolist()]
    with zipfile.ZipFile(dst, "w") as zout:
        for item, b in items:
            zout.writestr(item, b)


def test_weights_that_are_not_finite_float_tensors_are_refused(tmp_path):
    import io

    import torch

    run = _policy_copy(tmp_path / "p")
    with zipfile.ZipFile(SHIPPED / "model.zip") as zf:
        state = torch.load(io.BytesIO(zf.read("policy.pth")), weights_only=True)
    name = next(k for k in state if k.endswith("log_std")) if any(k.endswith("log_std") for k in state) else \
        next(iter(state))
    for bad, match in ((float("nan"), "is not finite"), (None, "is not a float tensor")):
        st = dict(state)
        st[name] = torch.full_like(st[name], bad) if bad is not None else st[name].to(torch.int64)
        buf = io.BytesIO()
        torch.save(st, buf)
        _rewrite_zip_member(SHIPPED / "model.zip", run / "model.zip", "policy.pth", buf.getvalue())
        with pytest.raises(UserInputError, match=f"its weight '{name}' {match}"):
            load_agent(run / "model.zip")
    _rewrite_zip_member(SHIPPED / "model.zip", run / "model.zip", "policy.pth", b"not a torch file" * 8)
    with pytest.raises(UserInputError, match="its policy.pth is not a torch weights file"):
        load_agent(run / "model.zip")
    _rewrite_zip_member(SHIPPED / "model.zip", run / "model.zip", "data", b"[1, 2]")
    with pytest.raises(UserInputError, match="not a readable Stable-Baselines3 model .*JSON list"):
        load_agent(run / "model.zip")


@pytest.mark.parametrize("change, match", [
    ({"ret_var": -1.0}, r"ret_var = -1.0 \(needs >= 0\)"),
    ({"gamma": 2.0}, r"gamma = 2.0 \(needs 0 < gamma <= 1\)"),
    ({"count": 0.0}, r"count = 0.0 \(needs > 0\)"),
    ({"ret_mean": None}, "not a valid normalisation file for training on"),
])
def test_resumed_training_checks_the_reward_statistics_too(change, match, tmp_path):
    from magnav_agents.factory import restore_vecnormalize
    from magnav_gym.config import make_config
    from magnav_gym.envs.sb3 import MagNavSB3VecEnv

    run = _policy_copy(tmp_path / "p")
    venv = MagNavSB3VecEnv(1, make_config(run / "env.yaml"))
    restore_vecnormalize(venv, run / "vecnormalize.json")  # the file as `magnav train` wrote it
    _rewrite_json(run / "vecnormalize.json", **change)
    with pytest.raises(UserInputError, match=match):
        restore_vecnormalize(venv, run / "vecnormalize.json")


@pytest.mark.parametrize("space, match", [
    ("  learning_rat: {type: loguniform, low: 1.0e-4, high: 1.0e-3}\n",  # was KeyError: 'score' after Ray ran
     "space.learning_rat: not a PPO hyperparameter; did you mean 'learning_rate'?"),
    ("  gamma: {type: uniform, low: 0.9, hgh: 0.99}\n", "space.gamma: a uniform distribution has the keys"),
    ("  gamma: {type: uniform, low: 0.9, high: .inf}\n", "space.gamma: needs finite numbers"),
])
def test_tune_refuses_a_mistyped_space_before_ray_starts(space, match, tmp_path, capsys, monkeypatch):
    import magnav_gym.experiments.execution as E
    from magnav_gym.cli import main

    def no_ray(*a, **k):
        raise AssertionError("Ray was started")

    monkeypatch.setattr(E, "RayBackend", no_ray)
    (tmp_path / "space.yaml").write_text("base: configs/agents/ppo.yaml\nspace:\n" + space)
    rc = main(["tune", "--algo", "ppo", "--space", str(tmp_path / "space.yaml"), "--trials", "1", "--timesteps",
               "20000", "--eval-every", "10000", "--out", str(tmp_path / "t")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and match in err[0], err
    assert not (tmp_path / "t").exists()


def test_tune_refuses_a_base_that_is_not_a_recipe(tmp_path, monkeypatch):
    from magnav_agents.tune import tune_hyperparameters

    (tmp_path / "space.yaml").write_text("base: configs/env/mc.yaml\nspace:\n  gamma: {type: uniform, low: 0.9, "
                                         "high: 0.99}\n")
    with pytest.raises(ConfigError, match="no 'MagNav-v0' mapping of hyperparameters"):
        tune_hyperparameters("ppo", space=tmp_path / "space.yaml", trials=1, timesteps=20_000, eval_every=10_000,
                             out=tmp_path / "t", quiet=True)


@pytest.mark.parametrize("blob, match", [
    (b"\xff\xfe" + "config: {}\n".encode("utf-16-le"), "run.yaml: not UTF-8 text (a UTF-16 file)"),  # was UnicodeDecodeError
    (b"- 1\n- 2\n", "run.yaml: holds no 'config' mapping"),  # was AttributeError: 'list' has no 'get'
])
def test_an_unreadable_training_record_is_named(blob, match, tmp_path, capsys):
    run = _policy_copy(tmp_path / "p", drop=("env.yaml",))
    (run / "run.yaml").write_bytes(blob)
    _evaluate_one_line(capsys, run, tmp_path, match)


@pytest.mark.parametrize("recipe, match", [
    ("{not json", "recipe.json: not readable JSON"),
    ('{"seeds": 3}', "'seeds' must be a non-empty list of training seeds"),  # was TypeError: 'int' not iterable
    ('[0, 1]', "'seeds' must be a non-empty list"),
])
def test_benchmark_refuses_a_malformed_recipe_file(recipe, match, tmp_path):
    from magnav_gym.experiments.benchmark import recipe_seeds

    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "recipe.json").write_text(recipe)
    with pytest.raises(ConfigError, match=match):
        recipe_seeds("r", tmp_path / "r")


def test_a_model_zip_cannot_make_the_loader_read_a_huge_directory_or_inflate_huge_tensors(tmp_path, monkeypatch):
    import io

    import magnav_agents.factory as F

    run = _policy_copy(tmp_path / "p")
    with zipfile.ZipFile(run / "model.zip", "a") as zf:  # 100 extra entries: the directory is not read
        for k in range(100):
            zf.writestr(f"pad{k}", b"")
    with pytest.raises(UserInputError, match="106 entries; an SB3 model has 6, at most 64 are read"):
        load_agent(run / "model.zip")
    inner = io.BytesIO()  # a policy.pth of a few kB whose one tensor record inflates to 4 MB
    with zipfile.ZipFile(inner, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("archive/data/0", b"\0" * 2**22)
    _rewrite_zip_member(SHIPPED / "model.zip", run / "model.zip", "policy.pth", inner.getvalue())
    monkeypatch.setattr(F, "MAX_WEIGHTS_BYTES", 2**21)
    with pytest.raises(UserInputError, match=r"policy.pth declares 4194304 bytes of tensors \(at most 2097152"):
        load_agent(run / "model.zip")


def test_statistics_files_are_bounded_in_size(tmp_path, monkeypatch):
    import magnav_agents.factory as F

    run = _policy_copy(tmp_path / "p")
    F.load_normalization(run / "vecnormalize.json", 16)  # the file as shipped reads
    monkeypatch.setattr(F, "MAX_STATS_BYTES", 100)
    with pytest.raises(UserInputError, match="bytes, more than the 100 statistics may have"):
        load_agent(run / "model.zip")


@pytest.mark.parametrize("argv", [["--seeds", "0-1", "--out", "{f}"], ["--seeds", "0-1", "--out", "{f}/sub"],
                                  ["--out", "{f}"], ["--resume", "--out", "{f}"]])
def test_train_names_a_file_in_the_way_of_its_out(tmp_path, capsys, argv):
    """A file where train's folder should be is named as such (was "File exists" or "does not exist")."""
    from magnav_gym.cli import main

    f = tmp_path / "a-file"
    f.write_text("x")
    assert main(["train", "--algo", "ppo", *[a.format(f=f) for a in argv]]) != 0
    err = capsys.readouterr().err
    assert str(f) in err and ("is a file, not a" in err or "a file of that name is in the way" in err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert f.read_text() == "x"
