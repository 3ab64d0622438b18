"""action.residual: the action is a correction added to the paper's mode 3 (controllers/residual.py)."""

import numpy as np
import pytest

import magnav_gym  # noqa: F401
from magnav_gym.config import ConfigError, make_config
from magnav_gym.controllers.modes import Mode3
from magnav_gym.envs.magnav_env import MagNavEnv
from magnav_gym.envs.vector_env import MagNavVectorEnv

BASE = {"scenario": "train_mix", "action": {"mode": "incremental"}}
RESIDUAL = {**BASE, "action": {"mode": "incremental", "residual": "mode3", "residual_scale": 0.4},
            "observation": {"frame": "relative", "history_frames": [1, 2]}}


def test_zero_residual_is_mode3_step_for_step():
    """With a = 0 the env runs mode 3 itself: the same plants as the scripted Mode3 in an absolute-frame env,
    bit for bit (the base controller sees the same measurements, whatever frame the agent sees)."""
    n = 3
    plain, residual = make_config(BASE), make_config(RESIDUAL)
    m3 = Mode3(plain)
    ea, er = MagNavVectorEnv(n, config=plain), MagNavVectorEnv(n, config=residual)
    oa, _ = ea.reset(seed=5, options=m3.reset_options())
    er.reset(seed=5, options=m3.reset_options())
    state = None
    for _ in range(120):
        act, state = m3.predict(oa, state)
        oa, ra, *_, ia = ea.step(act)
        _, rr, *_, ir = er.step(np.zeros((n, 2), np.float32))
        assert np.array_equal(ia["state"], ir["state"]) and np.array_equal(ra, rr)


def test_applied_action_is_the_clipped_sum():
    env = MagNavEnv(config=RESIDUAL)
    env.reset(seed=2)
    core = env.core
    ix = env.layout.index
    rng = np.random.default_rng(1)
    saw_clip = False
    for _ in range(40):
        a = rng.uniform(-1, 1, 2)
        probe = core._observe(np.arange(1), core.residual_base.layout, core._base_inv_scales)
        st = core.residual_base.state.copy()
        base = core.residual_base.actions(probe, core.command)[0]
        core.residual_base.state[:] = st  # undo the probe's step of the controller's memory
        want = np.clip(base + 0.4 * a, -1, 1)
        saw_clip |= bool(np.any(np.abs(base + 0.4 * a) > 1))
        obs, *_ = env.step(a.astype(np.float32))
        got = np.array([obs[ix["prev_action_x"]], obs[ix["prev_action_theta"]]])
        assert got == pytest.approx(want.astype(np.float32), abs=1e-6)
    assert saw_clip  # the clip was exercised


def test_nan_residual_action_raises_and_leaves_the_base_memory_alone():
    env = MagNavEnv(config=RESIDUAL)
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    before = env.core.residual_base.state.copy()
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.array([np.nan, 0.0], np.float32))
    assert np.array_equal(env.core.residual_base.state, before, equal_nan=True)


def test_residual_options_are_checked():
    with pytest.raises(ConfigError, match="action.residual = .mode4."):
        make_config({"action": {"residual": "mode4"}})
    with pytest.raises(ConfigError, match="residual_scale = 0.0"):
        make_config({"action": {"residual": "mode3", "residual_scale": 0.0}})
    with pytest.raises(ConfigError, match="residual_scale"):
        make_config({"action": {"residual_scal": 0.5}})
