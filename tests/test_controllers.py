"""The paper's controllers: estimator, inverse problem, the three modes on the nominal plant, protocol."""

import math

import numpy as np
import pytest

from magnav_gym.controllers import Mode1, Mode2, Mode3, make_policy
from magnav_gym.controllers.estimator import SavitzkyGolay, sg_weights
from magnav_gym.controllers.inverse import ForceMap, solve_window
from magnav_gym.experiments.rollout import rollout, trial_seeds
from magnav_gym.params import profile
from magnav_gym.physics import force_table, magnetic_force

def test_sg_weights_are_models_printed_ones():
    w = sg_weights(1 / 30)
    np.testing.assert_allclose(w[0], [0.12727, -0.01818, -0.10303, -0.12727, -0.09091, 0.00606, 0.16364,
                                      0.38182, 0.66061], atol=1e-5)
    np.testing.assert_allclose(w[1] / 30, [0.17576, 0.01061, -0.10260, -0.16385, -0.17316, -0.13052,
                                           -0.03593, 0.11061, 0.30909], atol=1e-5)


def test_estimator_exact_on_quadratics_and_noise_level():
    T = 1 / 30
    sg = SavitzkyGolay(T)
    buf, cnt = np.zeros((1, 9)), np.zeros(1)
    for k in range(12):  # x = 1 + 2 t + 3 t^2: a quadratic fit is exact
        t = k * T
        x, v, a = sg.update(buf, cnt, np.array([1 + 2 * t + 3 * t * t]))
    assert x[0] == pytest.approx(1 + 2 * t + 3 * t * t, abs=1e-12)
    assert v[0] == pytest.approx(2 + 6 * t, abs=1e-9) and a[0] == pytest.approx(6, abs=1e-7)
    # sine with the camera noise (sigma 5e-5 m): MODEL §5.1 quotes 7.1e-4 m/s output noise
    rng = np.random.default_rng(0)
    n = 2000
    buf, cnt = np.zeros((n, 9)), np.zeros(n)
    w = 2 * math.pi * 0.25
    for k in range(40):
        t = k * T
        _, v, _ = sg.update(buf, cnt, 0.018 * np.sin(w * t) + 5e-5 * rng.standard_normal(n))
    err = v - 0.018 * w * math.cos(w * t)
    assert abs(err.mean()) < 3e-4 and 5e-4 < err.std() < 9e-4


def test_mode2_tilt_and_branch_match_model():
    m2 = Mode2()
    assert math.degrees(m2.theta_2) == pytest.approx(58.0, abs=1.0)
    dx, fx, n = m2.map.usable_branch(m2.theta_2)
    assert n.max() == pytest.approx(1.906e-6, rel=0.01)
    assert dx[0] == pytest.approx(-1.1e-3, abs=3e-4) and dx[-1] == pytest.approx(11.3e-3, abs=3e-4)
    assert np.all(np.diff(fx) < 0)


def test_inverse_problem_against_forward_field():
    p = profile("P")
    fmap = ForceMap(force_table(p), p.force_constant, p.weight)
    rng = np.random.default_rng(1)
    k = 40
    f_cmd = rng.uniform(-1.5e-7, 1.5e-7, k)
    out = np.zeros((k, 5))
    w = np.array([1e-7, 1e-7, math.radians(5), 1e-3, 5.0, 0.0, 0.0])  # no smoothness: pure inverse
    solve_window(fmap.fx, fmap.normal, fmap.stable, fmap.meta, np.zeros(k), np.zeros(k),
                 np.full(k, math.radians(75)), f_cmd, np.full(k, 0.8e-6), 3e-6, np.zeros(k), np.zeros(k),
                 0.02, math.radians(15), w, out)
    assert np.all(out[:, 4] == 1.0)
    offs = np.column_stack([out[:, 0], np.zeros(k), np.full(k, p.magnet.depth)])
    f = magnetic_force(offs, out[:, 1], p)
    assert np.max(np.abs(f[:, 0] - f_cmd)) < 3e-9  # table grid 0.1 mm x 0.5 deg
    assert np.all(p.weight - f[:, 2] <= 3e-6)
    assert np.all(np.abs(out[:, 1] - math.radians(75)) <= math.radians(15) + 1e-12)  # rate window


def test_inverse_respects_rate_window_and_smoothness():
    p = profile("P")
    fmap = ForceMap(force_table(p), p.force_constant, p.weight)
    out = np.zeros((1, 5))
    w = np.array([1e-7, 1e-7, math.radians(5), 1e-3, 5.0, 0.02, 0.02])
    solve_window(fmap.fx, fmap.normal, fmap.stable, fmap.meta, np.array([0.0]), np.array([-0.004]),
                 np.array([math.radians(70)]), np.array([1e-7]), np.array([0.8e-6]), 3e-6,
                 np.array([math.radians(70)]), np.array([0.004]), 0.004, math.radians(8), w, out)
    dx, th = out[0, 0], out[0, 1]
    assert abs((0.0 - dx) - (-0.004)) <= 0.004 + 1e-9  # magnet moves at most x_rate
    assert abs(th - math.radians(70)) <= math.radians(8) + 1e-9


@pytest.fixture(scope="module")
def nominal_runs():
    seeds = trial_seeds(3, 2)
    return {name: rollout(make_policy(name), {"scenario": {"horizon": 4.0}, "randomization": {"enabled": False}},
                          seeds) for name in ("mode1", "mode2", "mode3")}


def test_modes_order_normal_load_on_nominal_plant(nominal_runs):
    nmax = {k: r.metrics["NMax"].mean() for k, r in nominal_runs.items()}
    assert nmax["mode3"] < nmax["mode2"] < nmax["mode1"]
    assert nmax["mode1"] == pytest.approx(2.263e-6, rel=0.01)
    assert nmax["mode2"] == pytest.approx(1.906e-6, rel=0.01)
    inn = {k: r.metrics["In"].mean() for k, r in nominal_runs.items()}
    assert inn["mode3"] < inn["mode2"] < inn["mode1"]
    for r in nominal_runs.values():
        assert not r.terminated.any() and np.all(r.metrics["Er"] < 4e-3)


def test_predict_protocol_state_and_episode_start():
    pol = Mode3()
    obs = np.zeros((3, len(pol.layout)), np.float32)
    a1, s1 = pol.predict(obs, None, np.ones(3, bool))
    a2, s2 = pol.predict(obs, s1, np.array([False, True, False]))
    assert a1.shape == (3, 2) and a1.dtype == np.float32 and s1.shape == s2.shape
    assert s2[1, 9] == 1 and s2[0, 9] == 2  # sample counts: row 1 restarted, rows 0 and 2 went on
    single, _ = pol.predict(obs[0])
    assert single.shape == (2,)
    with pytest.raises(ValueError, match="state has shape"):
        pol.predict(obs, np.zeros((3, 2)))


def test_sb3_evaluate_policy_accepts_scripted_policy():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from magnav_gym.envs.magnav_env import MagNavEnv

    from stable_baselines3.common.vec_env import DummyVecEnv

    over = {"scenario.horizon": 1.0}
    venv = DummyVecEnv([lambda: Monitor(MagNavEnv(overrides=over))])
    venv.seed(3)
    returns, _ = evaluate_policy(Mode1(), venv, n_eval_episodes=2, deterministic=True, return_episode_rewards=True)
    # the same two episodes by hand: seed 3, then the env's own continuation of its stream
    env, pol, want = MagNavEnv(overrides=over), Mode1(), []
    for seed in (3, None):
        obs, _ = env.reset(seed=seed)
        state, total, done = None, 0.0, False
        while not done:
            action, state = pol.predict(obs[None], state)
            obs, r, term, trunc, _ = env.step(action[0])
            total, done = total + r, term or trunc
        want.append(total)
    np.testing.assert_allclose(returns, want, rtol=1e-6)  # Monitor sums float32-cast rewards


def test_unknown_policy_and_missing_file():
    from magnav_gym.config import make_config
    from magnav_gym.experiments.evaluate import load_policy

    with pytest.raises(ValueError, match="unknown policy 'mode4'"):
        make_policy("mode4")
    with pytest.raises(ValueError, match="unknown policy"):
        load_policy("mode4", make_config())
    with pytest.raises(FileNotFoundError, match="not found"):
        load_policy("does/not/exist.zip", make_config())


def test_every_policy_faces_the_same_plants():
    seeds = trial_seeds(7, 3)
    cfg = {"scenario": {"horizon": 0.5}}
    r1 = rollout(Mode1(), cfg, seeds)
    r3 = rollout(Mode3(), cfg, seeds)
    assert r1.perturbations == r3.perturbations and len({str(p) for p in r1.perturbations}) == 3
    again = rollout(Mode1(), cfg, [seeds[1]])
    assert again.metrics["Er"][0] == r1.metrics["Er"][1]  # a trial re-run alone gives the same row


def test_evaluate_cli_writes_results(tmp_path, capsys):
    from magnav_gym.cli import main

    out = tmp_path / "ev"
    assert main(["evaluate", "--policy", "mode2", "--episodes", "3", "--seed", "1", "--out", str(out)]) == 0
    for name in ("trials.csv", "summary.md", "summary.json", "run.yaml"):
        assert (out / name).is_file()
    assert "mode2: Er" in capsys.readouterr().out
    assert main(["evaluate", "--policy", "mode2", "--episodes", "3", "--out", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err  # earlier results are not replaced unless asked
    assert main(["evaluate", "--policy", "nope", "--episodes", "3", "--out", str(tmp_path / "ev2")]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["evaluate", "--policy", "mode1", "--episodes", "0", "--out", str(tmp_path / "ev3")]) == 2
    assert "--episodes 0" in capsys.readouterr().err


def test_sb3_zip_policy_through_the_evaluator(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from magnav_gym.envs.magnav_env import MagNavEnv
    from magnav_gym.experiments.evaluate import evaluate

    model = PPO("MlpPolicy", MagNavEnv(overrides={"scenario.horizon": 0.5}), n_steps=64, batch_size=32,
                n_epochs=1, seed=0, device="cpu")
    model.learn(64)
    path = tmp_path / "tiny.zip"
    model.save(path)
    # a zip alone does not say which env (observations, actions) it was trained in: refused, naming the fix
    with pytest.raises(FileNotFoundError, match="env.yaml or run.yaml"):
        evaluate(str(path), episodes=2, seed=1, out=str(tmp_path / "ev0"), progress=False, quiet=True)
    import yaml

    from magnav_gym.config import make_config, to_dict

    (tmp_path / "env.yaml").write_text(yaml.safe_dump(to_dict(make_config(overrides={"scenario.horizon": 0.5}))))
    res = evaluate(str(path), episodes=2, seed=1, out=str(tmp_path / "ev"), progress=False, quiet=True)
    er = res["summary"]["Er"]
    assert er["n"] == 2 and 0 < er["mean"] < 0.1 and (tmp_path / "ev" / "trials.csv").is_file()
    assert res["summary"]["T"]["mean"] == pytest.approx(0.5)  # the env of its record, not the default 12 s
