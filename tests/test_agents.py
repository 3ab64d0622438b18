"""Learned-agent plumbing: short PPO/SAC/TQC runs, save/load/predict with normalisation, resume, rl_zoo3."""

import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from magnav_agents.factory import load_agent, make_vec_env  # noqa: E402
from magnav_agents.train import load_hyperparams, train  # noqa: E402
from magnav_gym.config import ConfigError  # noqa: E402
from tiny_configs import PPO_YAML, SAC_YAML, replaced  # noqa: E402

SHORT = {"scenario.horizon": 1.0}


@pytest.fixture()
def confs(tmp_path):
    (tmp_path / "ppo.yaml").write_text(PPO_YAML)
    (tmp_path / "sac.yaml").write_text(SAC_YAML)
    (tmp_path / "tqc.yaml").write_text(SAC_YAML)  # TQC takes SAC's arguments (and its own, defaulted)
    return tmp_path


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "sac", "tqc"])
def test_short_training_save_load_predict(algo, confs, tmp_path):
    out = train(algo, config=confs / f"{algo}.yaml", out=tmp_path / algo, env_overrides=SHORT,
                checkpoint_every=128, eval_every=128, eval_episodes=2, progress=False, quiet=True)
    for name in ("model.zip", "vecnormalize.json", "run.yaml", "train.json", "curve.csv"):
        assert (out / name).is_file()
    assert not list(out.rglob("*.pkl"))  # nothing that needs unpickling
    rec = json.loads((out / "train.json").read_text())
    assert rec["total_timesteps"] >= 256 and rec["env_steps_per_s"] > 0
    assert list((out / "tb").rglob("events.out.tfevents*"))
    from magnav_agents.curves import read_scalars

    sc = read_scalars(out)
    for tag in ("eval/Er", "eval/NMax", "eval/cost", "task/cost"):  # eval/cost: promised, and now logged
        assert sc.get(tag) and all(np.isfinite(v) and v >= 0 for _, v in sc[tag]), tag
    pol = load_agent(out / "model.zip")
    assert pol.obs_rms is not None  # the statistics came with the model
    venv = make_vec_env(2, seed=3, overrides=SHORT, norm_path=out / "vecnormalize.json", training=False)
    obs_norm = venv.reset()
    raw = venv.get_original_obs()
    a_direct, _ = pol.model.predict(obs_norm, deterministic=True)
    a_policy, _ = pol.predict(raw, deterministic=True)
    np.testing.assert_allclose(a_direct, a_policy, atol=1e-6)


def test_resume_continues_from_last_checkpoint(confs, tmp_path):
    out = tmp_path / "run"
    train("ppo", config=confs / "ppo.yaml", out=out, timesteps=128, env_overrides=SHORT, checkpoint_every=128,
          eval_every=0, progress=False, quiet=True)
    first = sorted(p.name for p in (out / "checkpoints").glob("ckpt_*_steps.zip"))
    assert first == ["ckpt_128_steps.zip"]
    train("ppo", config=confs / "ppo.yaml", out=out, timesteps=384, env_overrides=SHORT, checkpoint_every=128,
          eval_every=0, resume=True, progress=False, quiet=True)
    rec = json.loads((out / "train.json").read_text())
    assert rec["resumed"] and rec["total_timesteps"] == 384  # no steps lost or redone
    assert (out / "checkpoints" / "ckpt_384_steps.zip").is_file()
    assert (out / "checkpoints" / "ckpt_vecnormalize_384_steps.json").is_file()


def test_training_errors(confs, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(replaced(PPO_YAML, "n_epochs", "n_epoch"))
    with pytest.raises(ConfigError, match="n_epoch"):
        load_hyperparams("ppo", bad)
    bad.write_text(replaced(SAC_YAML, "policy: MlpPolicy", "policy: LayerNormPolicy"))
    with pytest.raises(ConfigError, match="unknown policy 'LayerNormPolicy'.*LayerNormSACPolicy"):
        load_hyperparams("sac", bad)
    with pytest.raises(ValueError, match="unknown algorithm"):
        load_hyperparams("dqn")
    bad.write_text(replaced(SAC_YAML, "  batch_size: 32\n", "  batch_size: 32\n  top_quantiles_to_drop: 2\n"))
    with pytest.raises(ConfigError, match="top_quantiles_to_drop.*TQC.*top_quantiles_to_drop_per_net"):
        load_hyperparams("tqc", bad)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        train("ppo", config=confs / "ppo.yaml", out=tmp_path / "none", resume=True, quiet=True, progress=False)
    with pytest.raises(FileNotFoundError, match="not found"):
        make_vec_env(1, norm_path=tmp_path / "missing.json")


def test_tqc_without_sb3_contrib_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "sb3_contrib", None)  # makes `import sb3_contrib` fail
    with pytest.raises(ValueError, match="needs sb3-contrib: pip install"):
        load_hyperparams("tqc")


def test_shipped_hyperparameter_files_are_valid():
    for algo in ("ppo", "sac", "tqc"):
        hp = load_hyperparams(algo)
        assert hp["policy"] == "MlpPolicy" and hp["n_timesteps"] > 0


@pytest.mark.slow
def test_rl_zoo3_train_enjoy_optimize_and_evaluate(tmp_path):
    """The README's rl_zoo3 commands (issue 25 §3.1): rl_zoo3 reads configs/agents-style files with env_kwargs
    (the recipe's env), trains with periodic evaluation (--eval-freq: its eval env needs --eval-env-kwargs, or
    it runs plain MagNav-v0 and fails on the observation shape), enjoys, runs a two-trial --optimize with the
    default (median) pruner whose trials complete (without --eval-env-kwargs every trial was pruned), the
    curves command reads the zoo's TensorBoard folder and its evaluations.npz, and `magnav evaluate` takes the
    zoo run in its own env, refusing the pickled statistics until they are converted."""
    pytest.importorskip("rl_zoo3")
    conf = tmp_path / "ppo.yaml"
    conf.write_text(replaced(PPO_YAML, "MagNav-v0:\n", "MagNav-v0:\n  env_kwargs:\n    config: "
                                "configs/env/train_general.yaml\n"))
    eval_env = ["--eval-env-kwargs", "config:'configs/env/train_general.yaml'"]  # the README's, unquoted by a shell
    zoo = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "MagNav-v0", "--gym-packages",
           "magnav_gym", "--conf-file", str(conf), "-n", "256", "--seed", "0"]
    res = subprocess.run(zoo + ["-f", str(tmp_path / "logs"), "--eval-freq", "128", "--eval-episodes", "1",
                                "--tensorboard-log", str(tmp_path / "tb")] + eval_env,
                         capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    run = tmp_path / "logs" / "ppo" / "MagNav-v0_1"
    assert (run / "MagNav-v0.zip").is_file()
    with np.load(run / "evaluations.npz") as z:
        assert z["timesteps"].tolist() == [128, 256] and np.isfinite(z["results"]).all()  # 2 envs x 64 steps each
    from magnav_agents.curves import main as curves_main, read_runs

    runs = read_runs(tmp_path / "tb")
    assert list(runs) == ["MagNav-v0/PPO_1"] and [s for s, _ in runs["MagNav-v0/PPO_1"]["eval/mean_reward"]] == [128, 256]
    assert curves_main([str(tmp_path / "tb"), "--out", str(tmp_path / "zoo_curve.png")]) == 0
    res = subprocess.run([sys.executable, "-m", "rl_zoo3.enjoy", "--algo", "ppo", "--env", "MagNav-v0",
                          "--gym-packages", "magnav_gym", "-f", str(tmp_path / "logs"), "-n", "50", "--no-render"],
                         capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    # --seed 61: the random sampler's first two PPO draws are small (n_steps 64 and 32), so the trials are quick
    opt = [a if a != "0" else "61" for a in zoo]
    res = subprocess.run(opt + ["-f", str(tmp_path / "opt"), "-optimize", "--n-trials", "2", "--n-jobs", "1",
                                "--sampler", "random", "--n-evaluations", "1", "--eval-episodes", "1"] + eval_env,
                         capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Pruner: median" in res.stdout and "pruned" not in res.stdout + res.stderr
    (report,) = (tmp_path / "opt" / "ppo").glob("report_MagNav-v0_2-trials*.csv")
    import csv

    rows = list(csv.DictReader(report.open()))
    assert [r["state"] for r in rows] == ["COMPLETE", "COMPLETE"] and all(np.isfinite(float(r["value"])) for r in rows)
    from magnav_agents.factory import UnsafeFileError, convert_pickle
    from magnav_gym.experiments.evaluate import evaluate

    with pytest.raises(UnsafeFileError, match="pickle"):
        evaluate(str(run / "MagNav-v0.zip"), episodes=2, progress=False, quiet=True)
    import pickle

    pkl = run / "MagNav-v0" / "vecnormalize.pkl"
    stats = json.loads(convert_pickle(pkl).read_text())  # the user trusts their own run
    with open(pkl, "rb") as fh:
        vn = pickle.load(fh)  # noqa: S301 - the test's own file
    np.testing.assert_array_equal(stats["mean"], vn.obs_rms.mean)  # the zoo's statistics, carried over whole
    np.testing.assert_array_equal(stats["var"], vn.obs_rms.var)
    assert stats["clip_obs"] == vn.clip_obs and np.ptp(stats["mean"]) > 0  # learned, not the defaults
    r = evaluate(str(run / "MagNav-v0.zip"), episodes=2, progress=False, quiet=True)
    again = evaluate(str(run / "MagNav-v0.zip"), episodes=2, progress=False, quiet=True)
    er = r["summary"]["Er"]
    assert er["n"] == 2 and 0 < er["mean"] < 0.1 and er == again["summary"]["Er"]  # metres, deterministic


@pytest.mark.parametrize("name", ["ppo", "sac"])
def test_shipped_policy_evaluates_by_name(name, tmp_path):
    from magnav_gym.experiments.evaluate import evaluate, shipped_policies

    assert name in shipped_policies()
    res = evaluate(name, episodes=2, seed=7, out=str(tmp_path / "ev"), overrides={"scenario.horizon": 1.0},
                   progress=False, quiet=True)
    assert res["summary"]["NMax"]["n"] == 2 and res["terminated"] == 0


@pytest.mark.slow
def test_compare_writes_tables_and_boxplots(tmp_path):
    from magnav_gym.experiments.compare import compare

    out = compare(("mode1", "mode3", "ppo"), trials=3, seed=7, out=str(tmp_path / "cmp"), progress=False,
                  quiet=True)
    text = (out / "report.md").read_text()
    for part in ("## table4 (train)", "## monte_carlo (train)", "## robustness (test)", "Kruskal-Wallis",
                 "mode3 vs ppo", "| ppo | table4 |"):
        assert part in text
    assert "bench" not in text.split("## Tasks")[1].split("## Summary")[0]  # only compare's three tasks
    assert (out / "results.csv").is_file() and (out / "run.yaml").is_file() and (out / "er_nmax.png").is_file()


def test_learned_policy_refuses_a_mismatched_action_mapping(tmp_path):
    from magnav_gym.config import make_config
    from magnav_gym.experiments.evaluate import load_policy, shipped_policies

    with pytest.raises(ValueError, match="trained with action"):
        load_policy(str(shipped_policies()["ppo"]), make_config(overrides={"action.mode": "absolute"}))


def test_ppo_lagrangian_raises_the_multiplier_when_the_cost_exceeds_the_budget(tmp_path):
    from magnav_agents.lagrangian import LagrangianParams, LagrangianReward
    from magnav_gym.envs.sb3 import MagNavSB3VecEnv

    # the wrapper alone: r' = (r - lambda c) / (1 + lambda), episode costs recorded, projected ascent
    venv = LagrangianReward(MagNavSB3VecEnv(2, overrides={**SHORT, "reward.normal_limit": 1e-6}, seed=0),
                            LagrangianParams(budget=1.0, lr=0.5, init=2.0))
    venv.reset()
    venv.step_async(np.zeros((2, 2)))
    _, shaped, _, infos = venv.step_wait()
    raw = np.array([i["reward/tracking"] + i["reward/normal_force"] + i["reward/action_rate"] + i["reward/lost"]
                    + i["reward/excess"] for i in infos])
    cost = np.array([i["cost"] for i in infos])
    assert cost.min() > 0  # the magnet starts flat: N = 2.26 uN > 1 uN
    np.testing.assert_allclose(shaped, (raw - 2.0 * cost) / 3.0, rtol=1e-5)
    venv.finished_costs = [3.0, 5.0]
    assert venv.update() == 4.0 and venv.lam == pytest.approx(2.0 + 0.5 * (4.0 - 1.0))
    venv.finished_costs = [0.0]
    venv.lam = venv.integral = 0.2
    venv.update()
    assert venv.lam == 0.0  # projected onto lambda >= 0
    # the PID form with a clipped error (agents/lagrangian.py)
    pid = LagrangianReward(MagNavSB3VecEnv(2, overrides=SHORT, seed=0),
                           LagrangianParams(budget=1.0, lr=0.1, kp=0.5, kd=0.2, error_clip=5.0))
    pid.finished_costs = [101.0]  # e = 100, clipped to 5
    pid.update()
    assert pid.integral == pytest.approx(0.5) and pid.lam == pytest.approx(0.5 + 2.5)
    pid.finished_costs = [3.0]  # e = 2, J_c fell: no D term
    pid.update()
    assert pid.integral == pytest.approx(0.7) and pid.lam == pytest.approx(0.7 + 1.0)
    pid.finished_costs = [4.0]  # e = 3, J_c rose by 1
    pid.update()
    assert pid.lam == pytest.approx(1.0 + 1.5 + 0.2)
    pid.finished_costs = [0.0]  # e = -1: the proportional term releases at once
    pid.update()
    assert pid.integral == pytest.approx(0.9) and pid.lam == pytest.approx(0.4)
    # through magnav train: lagrangian.csv with a growing multiplier (mode-1-like loads exceed 1 uN)
    conf = tmp_path / "lag.yaml"
    conf.write_text(PPO_YAML + "  lagrangian:\n    budget: 0.0\n    lr: 0.01\n")
    out = train("ppo", config=conf, out=tmp_path / "lag", env_overrides={**SHORT, "reward.normal_limit": 1e-6},
                eval_every=0, progress=False, quiet=True)
    rows = (out / "lagrangian.csv").read_text().splitlines()
    assert rows[0] == "step,lambda,episode_cost,budget,integral" and len(rows) >= 3
    lams = [float(r.split(",")[1]) for r in rows[1:]]
    assert lams[-1] > lams[0] >= 0.0
    assert json.loads((out / "train.json").read_text())["hyperparameters"]["lagrangian"]["budget"] == 0.0


def test_ship_refuses_to_replace_a_shipped_recipe_and_writes_nothing_on_a_bad_run(tmp_path, monkeypatch):
    import shutil
    from pathlib import Path

    from magnav_agents import ship as ship_mod

    real = ship_mod.selection_score
    monkeypatch.setattr(ship_mod, "selection_score", lambda model: real(model, episodes=4))
    src = Path(ship_mod.__file__).resolve().parent / "policies" / "ppo" / "seeds" / "seed0"
    run = tmp_path / "run"
    shutil.copytree(src, run / "seed0")
    (run / "recipe.json").write_text(json.dumps({"algo": "ppo", "seeds": [0]}))
    dest = tmp_path / "policy"
    (dest / "seeds" / "seed9").mkdir(parents=True)
    (dest / "recipe.json").write_text('{"old": true}')
    (dest / "README.md").write_text("kept")

    with pytest.raises(FileExistsError, match="--replace"):
        ship_mod.ship(run, "p", dest)
    assert (dest / "recipe.json").read_text() == '{"old": true}' and (dest / "seeds" / "seed9").is_dir()
    assert ship_mod.main([str(run), "p", "--dest", str(dest)]) == 2

    (run / "seed0" / "train.json").unlink()  # an unfinished seed: refused before anything is touched
    with pytest.raises(FileNotFoundError, match="trained to the end"):
        ship_mod.ship(run, "p", dest, replace=True)
    assert (dest / "recipe.json").read_text() == '{"old": true}' and (dest / "seeds" / "seed9").is_dir()

    shutil.copy2(src / "train.json", run / "seed0" / "train.json")
    ship_mod.ship(run, "p", dest, replace=True)
    rec = json.loads((dest / "recipe.json").read_text())
    assert rec["shipped_seed"] == 0 and rec["seeds"] == [0]
    assert not (dest / "seeds" / "seed9").exists() and (dest / "README.md").read_text() == "kept"
    assert (dest / "seeds" / "seed0" / "model.zip").read_bytes() == (src / "model.zip").read_bytes()


def _tb_run(folder, points: dict[str, list[tuple[int, float]]]):
    """Event files written by SB3's own TensorBoard logger (what magnav train and rl_zoo3 use)."""
    from stable_baselines3.common.logger import configure

    log = configure(str(folder), ["tensorboard"])
    for step in sorted({s for v in points.values() for s, _ in v}):
        for tag, v in points.items():
            for s, x in v:
                if s == step:
                    log.record(tag, x)
        log.dump(step)
    log.close()


def test_curves_short_runs_zoo_layouts_and_the_command_line(tmp_path, capsys):
    """Issue 25 §3.8: a run with one evaluation draws its points (no blank panel, only panels with data);
    rl_zoo3's layouts (<tensorboard-log>/<env>/<ALGO>_<k>/, or only evaluations.npz) are read, one line per
    run; the command without an argument or on a folder with nothing to draw says so in one line."""
    from magnav_agents import curves

    short = tmp_path / "short"
    _tb_run(short / "tb" / "PPO_1", {"rollout/ep_rew_mean": [(256, -300.0)], "eval/Er": [(256, 2.0 ** -9)],
                                     "eval/cost": [(256, 4.0)]})
    assert curves.read_scalars(short) == {"rollout/ep_rew_mean": [(256, -300.0)], "eval/Er": [(256, 2.0 ** -9)],
                                          "eval/cost": [(256, 4.0)]}
    fig = curves.learning_curve_figure(short)
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_ylabel() for ax in shown] == ["episode return", "Er (mm), eval episodes",
                                                 "episode cost, eval episodes"]
    for ax in shown:  # every drawn panel has its point, as a visible marker
        (line,) = ax.get_lines()
        assert len(line.get_xdata()) == 1 and line.get_marker() == "o"
    assert shown[1].get_lines()[0].get_ydata()[0] == 1e3 * 2.0 ** -9  # mm

    zoo = tmp_path / "zoo_tb"
    for k, r in ((1, -500.0), (2, -400.0)):
        _tb_run(zoo / "MagNav-v0" / f"PPO_{k}", {"rollout/ep_rew_mean": [(64, r), (128, r + 50)],
                                                  "eval/mean_reward": [(128, r + 60)]})
    runs = curves.read_runs(zoo)
    assert sorted(runs) == ["MagNav-v0/PPO_1", "MagNav-v0/PPO_2"]
    assert runs["MagNav-v0/PPO_2"]["rollout/ep_rew_mean"] == [(64, -400.0), (128, -350.0)]
    fig = curves.learning_curve_figure(zoo)
    assert [len(ax.get_lines()) for ax in fig.axes if ax.get_visible()] == [2, 2]  # one line per zoo run

    npz = tmp_path / "zoo_logs" / "ppo" / "MagNav-v0_1"
    npz.mkdir(parents=True)
    np.savez(npz / "evaluations.npz", timesteps=np.array([100, 200]), results=np.array([[-9.0, -11.0], [-5.0, -7.0]]),
             ep_lengths=np.array([[30, 30], [30, 30]]))
    assert curves.read_scalars(tmp_path / "zoo_logs")["eval/mean_reward"] == [(100, -10.0), (200, -6.0)]
    assert curves.main([str(tmp_path / "zoo_logs"), "--out", str(tmp_path / "c.png")]) == 0
    assert (tmp_path / "c.png").stat().st_size > 1000

    with pytest.raises(SystemExit) as e:
        curves.main([])  # argparse's usage line, not an IndexError
    assert e.value.code == 2 and "run" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert curves.main([str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no learning-curve scalars" in err and "--tensorboard-log" in err
    assert curves.main([str(tmp_path / "missing")]) == 2 and "is not a folder" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["ppo", "mode3"])
def test_scoring_setup_scores_as_magnav_evaluate_with_plain_sb3(name):
    """Issue 25 §3.4: evaluate_policy on scoring_setup's env gives, episode by episode, the metrics of the
    project's own rollout on the same trial seeds (the policy's env and JSON statistics; mode 3's start pose)."""
    from stable_baselines3.common.evaluation import evaluate_policy

    from magnav_agents.scoring import episode_metrics, model_path, scoring_setup
    from magnav_gym.config import make_config, to_dict
    from magnav_gym.experiments.evaluate import load_policy
    from magnav_gym.experiments.rollout import rollout, trial_seeds

    over = {"scenario.horizon": 1.0}
    policy, venv = scoring_setup(name, n_envs=3, seed=7, overrides=over)
    found: list = []
    returns, lengths = evaluate_policy(policy, venv, n_eval_episodes=3, return_episode_rewards=True,
                                       callback=episode_metrics(found))
    if name == "mode3":
        cfg = make_config(overrides=over)
    else:
        from magnav_agents.factory import trained_interface

        cfg = make_config(to_dict(trained_interface(model_path(name))), overrides=over)
        from stable_baselines3 import PPO

        obs = venv.reset()  # plain SB3: PPO.load on the same env acts as the rebuilt network does
        np.testing.assert_allclose(PPO.load(model_path(name), device="cpu").predict(obs, deterministic=True)[0],
                                   policy.predict(obs, deterministic=True)[0], atol=1e-6)
    ref = rollout(load_policy(name, cfg), cfg, trial_seeds(7, 3))
    assert lengths == [30, 30, 30] and len(found) == 3
    for k in ("Er", "NMax"):
        np.testing.assert_allclose([m[k] for m in found], ref.metrics[k], rtol=1e-9)


def test_sb3_env_reset_options_apply_to_every_reset():
    from magnav_gym.envs.sb3 import MagNavSB3VecEnv
    from magnav_gym.params import UserInputError
    from magnav_gym.physics import plant as P

    venv = MagNavSB3VecEnv(2, overrides={"scenario.horizon": 0.1}, seed=0, reset_options={"theta0": 1.0})
    venv.reset()
    assert np.allclose(venv.core.state[:, P.S_THETA_M], 1.0)
    for _ in range(3):  # 3 frames: both envs end and are reset inside step_wait
        _, _, done, _ = venv.step(np.zeros((2, 2), np.float32))
    assert done.all() and np.allclose(venv.core.state[:, P.S_THETA_M], 1.0)  # the autoreset took the options
    venv.set_options({"x0": 0.002})  # set_options adds to them, for the next reset only
    venv.reset()
    assert np.allclose(venv.core.state[:, P.S_X], 0.002) and np.allclose(venv.core.state[:, P.S_THETA_M], 1.0)
    assert MagNavSB3VecEnv(2, seed=[5, 9])._seeds == [5, 9]
    with pytest.raises(UserInputError, match="3 seeds for 2 envs"):
        MagNavSB3VecEnv(2, seed=[1, 2, 3])
    with pytest.raises(UserInputError, match="reset_options"):
        MagNavSB3VecEnv(2, reset_options=1.0)
    with pytest.raises(UserInputError, match="not a shipped policy"):
        from magnav_agents.scoring import scoring_setup

        scoring_setup("no-such-policy")


@pytest.mark.slow
def test_readme_plain_sb3_scoring_example_runs(capsys):
    """The README's example of magnav_agents.scoring, run as printed (issue 25 §3.4)."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    section = text.split("#### Scoring a policy with plain Stable-Baselines3", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert "scoring_setup" in code and "PPO.load" in code
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)  # noqa: S102 - the project's own README
    out = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in out] == ["ppo", "mode3"] and all("Er " in line for line in out)
    assert np.isfinite(scope["mean"]) and scope["mean"] < 0
