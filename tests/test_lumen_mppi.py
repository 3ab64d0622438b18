"""LumenMPPI (controllers/lumen_mppi.py): validation, the predict protocol, seeding, the planner's model against
the env (the oracle's predicted cost equals the env's reward sum), and one behavioural test on a short straight
lumen."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import magnav_gym  # noqa: F401 - registers the ids
from magnav_gym.controllers.lumen_modes import LumenMode1, run_episodes
from magnav_gym.controllers.lumen_mppi import LumenMPPI
from magnav_gym.envs.lumen_env import MagNavLumenEnv
from magnav_gym.params import UserInputError

QUIET = {"plant.sensor.position_noise": 0.0}
# a 30 mm straight lumen, one reference speed: an episode of ~80 frames
SHORT = {"task.lumen": {"centerline": [[-0.015, 0.0], [0.015, 0.0]], "width": 0.004}, "task.horizon": 4.0,
         "task.reference.speed": [0.01, 0.01], "task.reference.start_delay": [0.0, 0.0],
         "task.reference.ramp": [0.3, 0.3]}


@pytest.fixture(scope="module")
def arc_env():
    return MagNavLumenEnv(overrides={"task.family": "arc", **QUIET})


@pytest.mark.parametrize("kw, match", [
    ({"samples": 1}, "samples"), ({"samples": 12.5}, "samples"), ({"horizon": 0}, "horizon"),
    ({"horizon": True}, "horizon"), ({"temperature": 0.0}, "temperature"), ({"temperature": "hot"}, "temperature"),
    ({"sigma": -0.1}, "sigma"), ({"sigma": (0.1, 0.1)}, "sigma"), ({"sigma": [0.1, 0.1, 0.1, np.nan]}, "sigma"),
    ({"sigma": 2.0}, "sigma"), ({"reach": 8.0}, "millimetres"), ({"reach": 0}, "reach"),
    ({"smoothing": 1.0}, "smoothing"), ({"prior_fraction": 0.7}, "prior_fraction"),
    ({"substep_factor": 0}, "substep_factor"), ({"substep_factor": 1000}, "substep"),
])
def test_bad_arguments_are_refused_with_the_fix(arc_env, kw, match):
    with pytest.raises(UserInputError, match=match):
        LumenMPPI(arc_env, **kw)


def test_wrong_envs_are_refused():
    with pytest.raises(UserInputError, match="absolute"):
        LumenMPPI(MagNavLumenEnv(overrides={"action.mode": "incremental"}))
    with pytest.raises(UserInputError, match="MagNav-Lumen env"):
        LumenMPPI(gym.make("MagNav-v0"))
    venv = gym.make_vec("MagNav-Lumen-Arc-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(UserInputError, match="one env"):
        LumenMPPI(venv)


def test_predict_protocol_shapes_and_state(arc_env):
    pol = LumenMPPI(arc_env, samples=16, horizon=4)
    obs, _ = arc_env.reset(seed=0)
    a, st = pol.predict(obs, None, np.array([True]), True)
    assert a.shape == (4,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
    assert st.shape == (1, 4, 4) and np.all(np.isfinite(st))
    a1, st1 = pol.predict(obs[None], st, np.array([False]))
    assert a1.shape == (1, 4) and st1.shape == (1, 4, 4)
    assert np.isclose(pol.last_weights.sum(), 1.0) and pol.last_costs.shape == (16,)
    with pytest.raises(UserInputError, match="state"):
        pol.predict(obs, np.zeros((1, 3, 4)))
    with pytest.raises(UserInputError, match="one env"):
        pol.predict(np.stack([obs, obs]))
    with pytest.raises(UserInputError, match="observation"):
        pol.predict(obs[:-1])
    # episode_start rebuilds the nominal from the env (the state passed is ignored)
    _, st_a = LumenMPPI(arc_env, samples=16, horizon=4, seed=3).predict(obs, None)
    _, st_b = LumenMPPI(arc_env, samples=16, horizon=4, seed=3).predict(obs, st1 + 0.5, np.array([True]))
    assert np.array_equal(st_a, st_b)


def _actions(env, pol, seed, n):
    obs, _ = env.reset(seed=seed)
    st, out = None, []
    for _ in range(n):
        a, st = pol.predict(obs, st)
        obs, *_ = env.step(a)
        out.append(a)
    return np.array(out)


def test_seeded_planner_repeats_and_the_seed_matters(arc_env):
    a = _actions(arc_env, LumenMPPI(arc_env, samples=16, horizon=4, seed=7), 1, 5)
    b = _actions(arc_env, LumenMPPI(arc_env, samples=16, horizon=4, seed=7), 1, 5)
    c = _actions(arc_env, LumenMPPI(arc_env, samples=16, horizon=4, seed=8), 1, 5)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_oracle_model_predicts_the_env_reward_sum(arc_env):
    """With the env's own integration (substep_factor 1) the rollout of a sequence from the env's state costs
    exactly -(the env's rewards) of that sequence: the planner and the env are one model."""
    pol = LumenMPPI(arc_env, samples=3, horizon=6, substep_factor=1, reach=0.02)  # the env's model, no extra term
    coarse = LumenMPPI(arc_env, samples=3, horizon=6, reach=0.02)
    obs, _ = arc_env.reset(seed=2)
    mode1, st = LumenMode1(arc_env), None
    for _ in range(10):  # off the start state: the MO moving
        a, st = mode1.predict(obs, st)
        obs, *_ = arc_env.step(a)
    rng = np.random.default_rng(0)
    seqs = np.clip(pol.initial_state()[0][None] + 0.05 * rng.standard_normal((3, 6, 4)), -1, 1)
    seqs[:, :, 3] = np.clip(seqs[:, :, 3] + 0.5, -1, 1)  # a tilt that loads the floor
    snapshot = [arc_env.core.state.copy(), arc_env.core.command.copy(), arc_env.core.prev_action.copy()]
    predicted = pol.rollout_costs(seqs)
    approx = coarse.rollout_costs(seqs)
    assert np.array_equal(arc_env.core.state, snapshot[0])  # planning leaves the env alone
    assert np.all(np.isfinite(predicted)) and predicted.std() > 0
    for k in range(3):
        env = MagNavLumenEnv(overrides={"task.family": "arc", **QUIET})
        env.reset(seed=2)
        env.core.state[:] = snapshot[0]
        env.core.command[:] = snapshot[1]
        env.core.prev_action[:] = snapshot[2]
        env.core.frame[:] = arc_env.core.frame
        env.core.ref_now[:] = arc_env.core.ref_now
        total = 0.0
        for j in range(6):
            _, r, te, tr, _ = env.step(seqs[k, j])
            total += r
            assert not (te or tr)
        assert abs(predicted[k] + total) <= 1e-9 * max(1.0, abs(total))
        assert abs(approx[k] + total) <= 0.05 * abs(total)  # the default coarse model: within 5 % here


def test_mppi_tracks_a_short_straight_lumen_better_than_mode1():
    env = MagNavLumenEnv(overrides={**SHORT, **QUIET})
    mppi = run_episodes(env, LumenMPPI(env, samples=32, horizon=6), 1, seed=0)[0]
    mode1 = run_episodes(env, LumenMode1(env), 1, seed=0)[0]
    assert mppi["success"] == 1.0 and not mppi["lost"]
    assert mppi["Er"] < 0.5 * mode1["Er"] and mppi["Er"] < 1e-3, (mppi["Er"], mode1["Er"])  # 0.33 vs 1.96 mm


def test_results_table_keeps_common_seeds(tmp_path, capsys):
    import json

    from magnav_gym.controllers.lumen_mppi import main

    base = {"Er": 1e-3, "ErMax": 2e-3, "cross_rms": 1e-4, "NMax": 2e-6, "N_rms": 1.5e-6, "N_side_max": 0.0,
            "success": 1.0, "lost": False, "ms_per_step": 10.0, "cpu_ms_per_step": 5.0}
    rows = [{**base, "id": "A", "controller": "mppi", "seed": s} for s in (0, 1)]
    rows += [{**base, "id": "A", "controller": "mode1", "seed": s, "Er": 3e-3} for s in (0, 1, 2)]
    f = tmp_path / "r.jsonl"
    f.write_text("".join(json.dumps(r) + "\n" for r in rows))
    main(["--table", str(f), "--same-seeds"])
    out = capsys.readouterr().out
    assert "| A | mode1 | 2 | 2 | 0 | 3.000 |" in out and "| A | mppi | 2 | 2 | 0 | 1.000 |" in out
    main(["--table", str(f)])
    assert "| A | mode1 | 3 |" in capsys.readouterr().out


@pytest.mark.slow  # the threaded kernel's first call starts its thread pool (~3 s on the loaded VM)
def test_threaded_rollouts_equal_the_serial_ones(arc_env):
    arc_env.reset(seed=4)
    ser = LumenMPPI(arc_env, samples=8, horizon=3, seed=1)
    thr = LumenMPPI(arc_env, samples=8, horizon=3, seed=1, threaded=True)
    seqs = np.clip(ser.initial_state()[0][None] + 0.05 * np.random.default_rng(2).standard_normal((8, 3, 4)), -1, 1)
    a, b = ser.rollout_costs(seqs), thr.rollout_costs(seqs)
    assert np.all(np.isfinite(a)) and np.allclose(a, b, rtol=1e-12, atol=0)
