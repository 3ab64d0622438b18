"""Every registered task id through the same checks: Gymnasium's and SB3's env checkers, same-seed
determinism, the horizon and info["metrics"] at the episode's end, vector env == single envs, pickling."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import magnav_gym  # noqa: F401
from magnav_gym.registration import TASKS

IDS = sorted(TASKS)


@pytest.mark.parametrize("env_id", IDS)
def test_checkers(env_id):
    check_env(gym.make(env_id).unwrapped, skip_render_check=True)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3.check_env(gym.make(env_id).unwrapped, warn=True)


@pytest.mark.parametrize("env_id", IDS)
def test_determinism_horizon_metrics_and_pickling(env_id):
    steps = TASKS[env_id][1]
    acts = np.random.default_rng(0).uniform(-0.3, 0.3, (steps, 2)).astype(np.float32)

    def episode():
        env = gym.make(env_id)
        obs, _ = env.reset(seed=3)
        out = [obs]
        for k, a in enumerate(acts):
            obs, r, term, trunc, info = env.step(a)
            out.append(np.concatenate([obs, [r]]))
            if term or trunc:
                return out, k + 1, term, info, env
        raise AssertionError("the episode did not end at its horizon")

    a, n, term, info, env = episode()
    b, *_ = episode()
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert "metrics" in info and info["metrics"]["T"] == pytest.approx(n / 30.0)
    if not term:
        assert n == steps  # truncated exactly at the registered horizon
    clone = pickle.loads(pickle.dumps(env))
    assert clone.unwrapped.config == env.unwrapped.config


@pytest.mark.parametrize("env_id", IDS)
def test_vector_equals_single(env_id):
    n = 3
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    vo, _ = venv.reset(seed=11)
    envs = [gym.make(env_id) for _ in range(n)]
    so = np.stack([e.reset(seed=11 + i)[0] for i, e in enumerate(envs)])
    np.testing.assert_array_equal(vo, so)
    rng = np.random.default_rng(1)
    for _ in range(20):
        act = rng.uniform(-0.5, 0.5, (n, 2)).astype(np.float32)
        vo, vr, vt, vtr, _ = venv.step(act)
        for i, e in enumerate(envs):
            o, r, t, tr, _ = e.step(act[i])
            np.testing.assert_array_equal(o, vo[i])
            assert r == vr[i] and t == vt[i] and tr == vtr[i]
