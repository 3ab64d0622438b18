"""The native vector env and the SB3 VecEnv equal N single envs, step by step."""

import gymnasium as gym
import numpy as np
import pytest

import magnav_gym  # noqa: F401
from magnav_gym.envs.magnav_env import MagNavEnv
from magnav_gym.physics import plant as P


def _single_envs(n, seed, **kw):
    envs = [MagNavEnv(**kw) for _ in range(n)]
    obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(envs)]
    return envs, np.stack(obs)


_RESIDUAL = {"scenario.horizon": 0.5, "action.residual": "mode3", "action.mode": "incremental"}


@pytest.mark.parametrize("n, overrides", [(5, None), (5, {"scenario.horizon": 0.5}),
                                          (P.PARALLEL_THRESHOLD + 6, {"scenario.horizon": 0.5}),
                                          (5, _RESIDUAL), (P.PARALLEL_THRESHOLD + 6, _RESIDUAL)])
def test_vector_equals_single_envs_across_autoreset(n, overrides):
    """Also for a batch above PARALLEL_THRESHOLD: the threaded plant and post-processing path, and with
    the residual action (the base controller's memory is one row per env, reset with it)."""
    venv = gym.make_vec("MagNav-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        overrides=overrides)
    vo, _ = venv.reset(seed=100)
    envs, so = _single_envs(n, 100, overrides=overrides)
    assert np.array_equal(vo, so)
    rng = np.random.default_rng(0)
    done = np.zeros(n, bool)
    ended = 0
    for _ in range(40):
        a = rng.uniform(-0.3, 0.3, (n, 2)).astype(np.float32)
        vo, vr, vt, vtr, vi = venv.step(a)
        for i, e in enumerate(envs):
            if done[i]:  # next-step autoreset: the vector env resets this env now
                o, _ = e.reset()
                r, t, tr = 0.0, False, False
                done[i] = False
            else:
                o, r, t, tr, info = e.step(a[i])
                assert np.array_equal(info["state"], vi["state"][i])
                done[i] = t or tr
                ended += done[i]
            assert np.array_equal(o, vo[i]) and r == vr[i] and t == vt[i] and tr == vtr[i]
    if overrides:
        assert ended >= n  # the horizon was crossed: autoreset was exercised


def test_plant_step_batch_equals_rows():
    from magnav_gym.params import profile, replace

    base = profile("P")
    plist = [replace(base, **{"contact.rolling_k0": k}) for k in (0.9e-4, 1.1e-4, 1.3e-4)]
    s = P.initial_state(base, 3)
    cmd = np.array([[0.004, 0.0], [0.004, 0.3], [-0.003, 1.0]])
    ref = P.reference_array(3, 0.018, 1.57)
    sb, db = P.plant_step(s, cmd, plist, ref)
    for i in range(3):
        si, di = P.plant_step(s[i], cmd[i], plist[i], ref[i])
        assert np.array_equal(sb[i], si[0]) and np.array_equal(db[i], di[0])


def test_vector_parallel_kernel_equals_serial():
    from magnav_gym.params import profile

    p = profile("P")
    n = P.PARALLEL_THRESHOLD + 3
    s = P.initial_state(p, n)
    cmd = np.column_stack([np.linspace(-0.01, 0.01, n), np.linspace(-1, 1, n)])
    packed = P.pack_batch([p] * n)
    ref = P.reference_array(n, 0.018, 1.57)
    outs = []
    for fn in (P._advance_serial, P._advance_parallel):
        st, dg = s.copy(), np.zeros((n, len(P.DIAG_FIELDS)))
        tb = P.force_table(p)
        for _ in range(5):
            fn(st, cmd, packed, ref, tb.data, tb.meta, dg, p.substeps, p.substep)
        outs.append(st)
    assert np.array_equal(outs[0], outs[1])


def test_sb3_vec_env_matches_single_envs():
    pytest.importorskip("stable_baselines3")
    from magnav_gym.envs.sb3 import MagNavSB3VecEnv

    n = 3
    venv = MagNavSB3VecEnv(n, seed=7, overrides={"scenario.horizon": 0.3})
    vo = venv.reset()
    envs, so = _single_envs(n, 7, overrides={"scenario.horizon": 0.3})
    assert np.array_equal(vo, so)
    a = np.full((n, 2), 0.05, np.float32)
    for k in range(12):
        vo, vr, vd, vinfo = venv.step(a)
        for i, e in enumerate(envs):
            o, r, t, tr, _ = e.step(a[i])
            assert np.isclose(vr[i], r, rtol=1e-6)
            if t or tr:
                assert vd[i] and np.array_equal(vinfo[i]["terminal_observation"], o)
                assert "metrics" in vinfo[i] and "episode" in vinfo[i]
                o, _ = e.reset()
            assert np.array_equal(vo[i], o)
