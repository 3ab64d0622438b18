"""The constrained task's comparison (``magnav constrained``): episode costs, mode 3 at the budget, a
PPO-Lagrangian recipe of two seeds with its cost curves."""

import csv
import json

import numpy as np
import pytest

from magnav_gym.experiments.benchmark import config_root
from magnav_gym.experiments.rollout import rollout, trial_seeds


def test_episode_cost_is_the_sum_of_info_cost_until_the_episode_ends():
    import gymnasium as gym

    from magnav_gym.config import make_config
    from magnav_gym.controllers import make_policy

    cfg = make_config(config_root() / "tasks" / "low_load.yaml", overrides={"scenario.horizon": 2.0})
    seeds = trial_seeds(3, 2)
    r = rollout(make_policy("mode1", cfg), cfg, seeds)
    env = gym.make("MagNav-LowLoad-v0", overrides={"scenario.horizon": 2.0}, max_episode_steps=60)
    pol = make_policy("mode1", cfg)
    for i, s in enumerate(seeds):
        obs, _ = env.reset(seed=s)
        total, state, start, done = 0.0, None, np.ones(1, bool), False
        while not done:
            a, state = pol.predict(obs[None], state=state, episode_start=start)
            start[:] = False
            obs, _, term, trunc, info = env.step(a[0])
            total += info["cost"]
            done = term or trunc
        assert r.cost[i] == pytest.approx(total, rel=1e-9) and total > 10  # mode 1 exceeds 1 uN throughout


@pytest.mark.slow
def test_constrained_end_to_end_with_a_two_seed_lagrangian_recipe(tmp_path):
    pytest.importorskip("stable_baselines3")
    from magnav_agents.train import train_seeds
    from tiny_configs import PPO_YAML

    from magnav_gym.experiments.constrained import constrained

    conf = tmp_path / "lag.yaml"
    conf.write_text(PPO_YAML + "  lagrangian:\n    budget: 1.0\n    lr: 0.02\n    kp: 0.1\n    error_clip: 5.0\n")
    rec = train_seeds("ppo", [0, 1], out=tmp_path / "recipe", config=conf,
                      env_config=config_root() / "env" / "train_lowload.yaml",
                      env_overrides={"scenario.horizon": 1.0}, eval_every=0, progress=False, quiet=True)
    out = constrained({"lag": str(rec / "seed*")}, trials=4, quick=True, tune_trials=2, out=tmp_path / "c",
                      progress=False, quiet=True)
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert {r["controller"] for r in rows} == {"mode1", "mode2", "mode3", "mode3-budget", "lag"}
    assert len(rows) == 4 * 6 and all(float(r["cost"]) >= 0 for r in rows)
    rep = json.loads((out / "report.json").read_text())
    assert rep["budget"] == 1.0 and rep["summary"]["mode1"]["within_budget"] == 0.0
    t = rep["mode3_budget_tuning"]
    assert t["tune_cost"] <= 1.0 and t["tune_seed"] != rep["seed"]  # tuned on seeds of its own, within budget
    text = (out / "report.md").read_text()
    for part in ("mode3-budget", "episode cost", "Across training seeds", "cost | mode3 vs lag"):
        assert part in text
    for f in ("er_cost.png", "cost_curves.png", "run.yaml"):
        assert (out / f).stat().st_size > 100
