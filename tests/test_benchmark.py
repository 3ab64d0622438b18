"""The evaluation suite: tasks and their declared split, same plants and noise for every controller, and
an end-to-end ``magnav benchmark`` run with a (tiny) learned recipe of two training seeds."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from magnav_gym.config import make_config
from magnav_gym.experiments.benchmark import (check_split, config_root, load_suite, run_controller, suite_seeds,
                                              task_env)
from magnav_gym.params import UserInputError
from magnav_gym.scenarios import TEST_FAMILIES, TRAIN_FAMILIES


def test_suite_declares_the_required_tasks_and_splits():
    su = load_suite()
    names = {t.name: t for t in su.tasks}
    assert su.seed == 7 and su.trials == 500
    for need in ("monte_carlo", "table4", "bench", "robustness"):
        assert need in names
    assert names["bench"].config.scenario.horizon == pytest.approx(20.3)
    assert names["table4"].config.scenario.amplitude == -0.03 and names["table4"].config.scenario.omega == 1.26
    test_fams = {f for t in su.tasks if t.split == "test" and t.config.scenario.kind == "family"
                 for f in t.config.scenario.families}
    assert len(test_fams) >= 3 and test_fams <= set(TEST_FAMILIES)
    rob = names["robustness"].config
    assert rob.plant.sensor.position_noise == 1e-4 and rob.plant.sensor.latency_frames == 1
    assert {p.sigma for p in rob.randomization.perturbations} == {0.3}


def test_training_config_never_draws_a_test_family():
    su = load_suite()
    train_cfg = make_config(config_root() / "env" / "train_general.yaml")
    assert set(train_cfg.scenario.families) == set(TRAIN_FAMILIES)
    assert check_split(su, train_cfg) == []
    leaky = make_config(train_cfg, overrides={"scenario.families": ["sine", "chirp"]})
    assert any("chirp" in p for p in check_split(su, leaky))


def test_every_shipped_recipe_carries_its_provenance_and_never_trained_on_a_test_family():
    """Each shipped benchmark recipe: every seed's weights, statistics, training env, command and timing,
    a shipped seed among them, and a training env that the suite's split holds the test tasks out of."""
    import json

    import yaml

    from magnav_gym.experiments.benchmark import shipped_recipes

    recipes = shipped_recipes()
    assert "ppo" in recipes
    su = load_suite()
    for name, root in recipes.items():
        rec = json.loads((root / "recipe.json").read_text())
        assert len(rec["seeds"]) >= 5 and rec["shipped_seed"] in rec["seeds"], name
        for s in rec["seeds"]:
            d = root / "seeds" / f"seed{s}"
            for f in ("model.zip", "vecnormalize.json", "env.yaml", "run.yaml", "train.json", "curve.csv"):
                assert (d / f).stat().st_size > 0, (name, s, f)
            run = yaml.safe_load((d / "run.yaml").read_text())
            assert run["seeds"]["seed"] == s and run["train"]["seed"] == s, (name, s)
            assert {"torch", "stable-baselines3", "magnav-gym"} <= set(run["versions"]) and run["argv"], (name, s)
            assert json.loads((d / "train.json").read_text())["wall_seconds_this_run"] > 0
            assert check_split(su, make_config(d / "env.yaml")) == [], (name, s)


def test_every_interface_faces_the_same_plants_references_and_noise():
    from magnav_gym.envs.vector_env import MagNavVectorEnv

    su = load_suite()
    learned_iface = make_config(config_root() / "env" / "train_general.yaml")
    for name in ("chirp", "robustness"):
        task = su.task(name)
        seeds = suite_seeds(su, 6)
        cores = []
        for iface in (None, learned_iface):
            venv = MagNavVectorEnv(6, task_env(task.config, iface))
            venv.reset(seed=seeds)
            cores.append(venv.core)
        a, b = cores
        assert a.perturbation == b.perturbation
        np.testing.assert_array_equal(a.packed, b.packed)  # the same sampled plants
        np.testing.assert_array_equal(a.reference, b.reference)  # the same references
        np.testing.assert_array_equal(a._noise.block, b._noise.block)  # the same camera noise
        np.testing.assert_array_equal(a._sigma, b._sigma)
        np.testing.assert_array_equal(a._lat, b._lat)
        assert b.config.observation == learned_iface.observation and b.config.action == learned_iface.action


class _Zero:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros((len(obs), 2), np.float32), state


def test_run_controller_is_batch_independent():
    su = load_suite()
    task = su.task("transit")
    seeds = suite_seeds(su, 8)
    from magnav_gym.controllers import make_policy

    whole = run_controller(make_policy("mode3", task.config), task, seeds)
    part = run_controller(make_policy("mode3", task.config), task, seeds[5:])
    for k in ("Er", "NMax", "In"):
        np.testing.assert_array_equal(whole[k][5:], part[k])


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.slow
def test_benchmark_end_to_end_with_a_two_seed_recipe(tmp_path):
    pytest.importorskip("stable_baselines3")
    from magnav_agents.train import train_seeds
    from magnav_gym.experiments.benchmark import benchmark

    conf = tmp_path / "ppo.yaml"
    conf.write_text("MagNav-v0:\n  n_envs: 2\n  n_timesteps: 128\n  policy: MlpPolicy\n  normalize: true\n"
                    "  n_steps: 64\n  batch_size: 32\n  n_epochs: 1\n  policy_kwargs:\n    net_arch: [8, 8]\n")
    rec = train_seeds("ppo", [0, 1], out=tmp_path / "recipe", config=conf,
                      env_config=config_root() / "env" / "train_general.yaml", eval_every=128, eval_episodes=2,
                      progress=False, quiet=True)
    assert (rec / "recipe.json").is_file() and (rec / "seed1" / "curve.csv").is_file()
    out = benchmark({"tiny": str(rec / "seed*")}, tasks=["monte_carlo", "transit"], trials=6, quick=True,
                    out=tmp_path / "bm", progress=False, quiet=True)
    rows = list(csv.DictReader(open(out / "results.csv")))
    labels = {(r["controller"], r["training_seed"]) for r in rows}
    assert labels == {("mode1", ""), ("mode2", ""), ("mode3", ""), ("mode1-paper", ""), ("mode2-paper", ""),
                      ("mode3-paper", ""), ("random", ""), ("tiny", "0"), ("tiny", "1")}
    assert len(rows) == 6 * 2 * 9
    text = (out / "report.md").read_text()
    for part in ("## Goal", "## Aggregate", "P(improvement over mode 3)", "## transit (test)", "Kruskal-Wallis"):
        assert part in text
    for f in ("er_nmax.png", "learning_curves.png", "report.json", "run.yaml"):
        assert (out / f).stat().st_size > 100
    with pytest.raises(FileExistsError):  # nothing is overwritten
        benchmark({"tiny": str(rec / "seed*")}, tasks=["transit"], trials=2, out=out, progress=False, quiet=True)


@pytest.mark.slow
def test_benchmark_seed_moves_every_trial_and_is_recorded(tmp_path, capsys):
    """--seed: another root for the trial seeds (a validation set for tuning), recorded in the report; a
    negative or non-integer seed is refused before anything is written."""
    import json

    from magnav_gym.cli import main
    from magnav_gym.experiments.benchmark import benchmark

    kw = {"tasks": ["transit"], "trials": 2, "sweep": False, "progress": False, "quiet": True}
    a = benchmark({}, out=tmp_path / "a", **kw)
    b = benchmark({}, out=tmp_path / "b", seed=8, **kw)
    ra, rb = (json.loads((d / "report.json").read_text()) for d in (a, b))
    assert ra["seed"] == 7 and rb["seed"] == 8
    er = []
    for d in (a, b):
        with open(d / "results.csv") as fh:
            er.append([float(r["Er"]) for r in csv.DictReader(fh) if r["controller"] == "mode3"])
    assert len(er[0]) == len(er[1]) == 2 and not set(er[0]) & set(er[1])
    for bad in (-1, 1.5, True):
        with pytest.raises(UserInputError, match="non-negative integer"):
            benchmark({}, out=tmp_path / "c", seed=bad, **kw)
    assert not (tmp_path / "c").exists()
    assert main(["benchmark", "--seed", "-3", "--tasks", "transit", "--trials", "2", "--no-sweep",
                 "--learned", "x=" + str(tmp_path / "none"), "--out", str(tmp_path / "d")]) == 2
    assert "non-negative integer" in capsys.readouterr().err and not (tmp_path / "d").exists()
