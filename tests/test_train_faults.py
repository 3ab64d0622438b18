"""Training runs survive faults: Ctrl-C saves and resumes, a damaged checkpoint is skipped, a run killed
before its first checkpoint starts again, a resume with another config is refused, and a rerun with the same
seed gives the same model file bit for bit."""

from __future__ import annotations

import json
import zipfile

import pytest
from tiny_configs import PPO_YAML, replaced

pytest.importorskip("stable_baselines3")

import magnav_agents.train as T  # noqa: E402
from magnav_gym.config import ConfigError  # noqa: E402

SHORT = {"scenario.horizon": 1.0}


@pytest.fixture()
def conf(tmp_path):
    p = tmp_path / "ppo.yaml"
    p.write_text(PPO_YAML)
    return p


def _run(conf, out, timesteps, **kw):
    return T.train("ppo", config=conf, out=out, timesteps=timesteps, env_overrides=SHORT, checkpoint_every=128,
                   eval_every=0, progress=False, quiet=True, **kw)


def _interrupt_at(monkeypatch, step):
    """Make the metrics callback raise KeyboardInterrupt once training passes ``step`` (a Ctrl-C)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Boom(BaseCallback):
        def _on_step(self):
            if self.num_timesteps >= step:
                raise KeyboardInterrupt
            return True

    monkeypatch.setattr(T, "_metrics_callback", lambda *a, **k: Boom())


def _weights(run):
    with zipfile.ZipFile(run / "model.zip") as zf:
        return zf.read("policy.pth")


def test_same_seed_gives_the_same_model_bit_for_bit(conf, tmp_path):
    a = _run(conf, tmp_path / "a", 256)
    b = _run(conf, tmp_path / "b", 256)
    assert _weights(a) == _weights(b)
    assert (a / "vecnormalize.json").read_bytes() == (b / "vecnormalize.json").read_bytes()


def test_ctrl_c_saves_a_checkpoint_and_resume_finishes_the_run(conf, tmp_path, monkeypatch):
    out = tmp_path / "run"
    with monkeypatch.context() as m:
        _interrupt_at(m, 100)  # before the first periodic checkpoint (128)
        with pytest.raises(KeyboardInterrupt, match="resume with"):
            _run(conf, out, 512)
    cks = T.checkpoints(out / "checkpoints")
    assert len(cks) == 1 and not (out / "model.zip").exists()
    _run(conf, out, 512, resume=True)
    rec = json.loads((out / "train.json").read_text())
    assert rec["total_timesteps"] >= 512 and rec["resumed"] and rec["runs"][-1]["from_checkpoint"] == cks[0].name


def test_a_run_killed_before_any_checkpoint_starts_again_on_resume(conf, tmp_path):
    out = tmp_path / "run"
    _run(conf, out, 256)
    for f in list((out / "checkpoints").iterdir()) + [out / "model.zip"]:
        f.unlink()  # as if killed before the first checkpoint
    _run(conf, out, 256, resume=True)
    assert json.loads((out / "train.json").read_text())["runs"][-1]["from_checkpoint"] is None


def test_a_damaged_checkpoint_is_skipped_for_the_previous_one(conf, tmp_path):
    out = tmp_path / "run"
    _run(conf, out, 384)
    newest, older = T.checkpoints(out / "checkpoints")[:2]
    newest.write_bytes(newest.read_bytes()[:1000])  # truncated, as by a kill during a save
    (out / "model.zip").unlink()
    with pytest.warns(UserWarning, match="damaged"):
        _run(conf, out, 512, resume=True)
    assert json.loads((out / "train.json").read_text())["runs"][-1]["from_checkpoint"] == older.name


def test_resume_refuses_another_env_config_or_hyperparameters(conf, tmp_path):
    out = tmp_path / "run"
    _run(conf, out, 128)
    with pytest.raises(ConfigError, match="env config differs"):
        T.train("ppo", config=conf, out=out, timesteps=256, env_overrides={"scenario.horizon": 2.0},
                checkpoint_every=128, eval_every=0, progress=False, quiet=True, resume=True)
    other = tmp_path / "other.yaml"
    other.write_text(replaced(PPO_YAML, "n_epochs: 1", "n_epochs: 2"))
    with pytest.raises(ConfigError, match="hyperparameters differs"):
        T.train("ppo", config=other, out=out, timesteps=256, env_overrides=SHORT, checkpoint_every=128,
                eval_every=0, progress=False, quiet=True, resume=True)


def test_a_checkpoint_without_its_normalisation_is_not_resumed_silently(conf, tmp_path):
    out = tmp_path / "run"
    _run(conf, out, 256)
    for f in (out / "checkpoints").glob("*.json"):
        f.unlink()
    with pytest.warns(UserWarning, match="normalisation"):
        _run(conf, out, 384, resume=True)  # no usable checkpoint: starts again, never without normalisation
    assert json.loads((out / "train.json").read_text())["runs"][-1]["from_checkpoint"] is None


@pytest.mark.parametrize("kw, match", [
    ({"checkpoint_every": 0}, "--checkpoint-every"),
    ({"n_envs": 0}, "--n-envs"),
    ({"timesteps": 10**12}, "--timesteps"),
    ({"eval_every": 5}, "--eval-every"),
])
def test_bad_training_arguments_are_refused_before_anything_is_written(conf, tmp_path, kw, match):
    out = tmp_path / "run"
    args = dict(config=conf, out=out, env_overrides=SHORT, progress=False, quiet=True, timesteps=128)
    args.update(kw)
    with pytest.raises(ConfigError, match=match):
        T.train("ppo", **args)
    assert not out.exists()


def test_unwritable_out_fails_before_training(conf, tmp_path):
    f = tmp_path / "a-file"
    f.write_text("x")
    from magnav_gym.fileio import OutputError

    with pytest.raises(OutputError, match="is a file, not a folder"):
        T.train("ppo", config=conf, out=f / "run", env_overrides=SHORT, progress=False, quiet=True, timesteps=128)
    assert f.read_text() == "x"  # nothing written where it could not go
