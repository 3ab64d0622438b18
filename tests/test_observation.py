"""Observation layouts (absolute and relative frame, history), camera latency of any length, sensing
randomised per episode, and the lost-MO reward term."""

from __future__ import annotations

import numpy as np
import pytest

from magnav_gym.envs.magnav_env import MagNavEnv
from magnav_gym.envs.reward import TERMS
from magnav_gym.envs.vector_env import MagNavVectorEnv
from magnav_gym.params import ParameterError
from magnav_gym.physics import plant as P
from magnav_gym.scenarios import reference_at

REL = {"observation.frame": "relative", "observation.history_frames": [1, 3], "action.mode": "incremental",
       "observation.preview_frames": [4, 12]}


def _steps(env, n, action=(0.1, 0.05)):
    out = []
    for _ in range(n):
        obs, _, term, trunc, info = env.step(np.array(action, np.float32))
        out.append((obs, info, env.core.cam[0].copy(), env.core.command[0].copy()))
        assert not (term or trunc)
    return out


def test_relative_frame_entries_are_offsets_of_the_camera_position():
    env = MagNavEnv(overrides=REL)
    assert env.layout.names == ("e_cam", "x_m_rel", "theta_m", "x_ref_dot", "ahead_4", "ahead_12", "dx_cam_1",
                                "dx_cam_3", "cmd_x_rel", "cmd_theta_rel", "prev_action_x", "prev_action_theta")
    env.reset(seed=3)
    rows = _steps(env, 40)
    lay, T = env.layout, env.core.period
    for k, (obs, info, cam, cmd) in enumerate(rows):
        s = info["state"]
        t = (k + 1) * T
        ref = env.core.reference[0]
        xr = reference_at(ref, t)[0]
        g = {n: lay.get(obs, n) for n in lay.names}
        tol = 2e-7  # float32 of value / scale
        assert g["e_cam"] == pytest.approx(xr - cam[0, 0], abs=tol)
        assert g["x_m_rel"] == pytest.approx(s[P.S_X_M] - cam[0, 0], abs=tol)
        assert g["ahead_12"] == pytest.approx(reference_at(ref, t + 12 * T)[0] - xr, abs=tol)
        if k >= 3:
            assert g["dx_cam_3"] == pytest.approx(cam[0, 0] - rows[k - 3][2][0, 0], abs=tol)
        assert g["cmd_x_rel"] == pytest.approx(cmd[0] - s[P.S_X_M], abs=tol)
        assert g["cmd_theta_rel"] == pytest.approx(cmd[1] - s[P.S_THETA_M], abs=2e-6)


def test_relative_observation_is_invariant_to_where_the_task_happens():
    """Shift the MO, the magnet and the reference by 10 mm: the plant is translation invariant along the
    channel (far from the stage ends), so the relative observations and rewards are the same."""
    a = MagNavEnv(overrides={**REL, "plant.sensor.position_noise": 0.0})
    b = MagNavEnv(overrides={**REL, "plant.sensor.position_noise": 0.0, "scenario.offset": 0.01})
    oa, _ = a.reset(seed=0)
    ob, _ = b.reset(seed=0, options={"x0": 0.01, "x_m0": 0.01})
    np.testing.assert_allclose(oa, ob, atol=1e-5)
    for act in np.random.default_rng(0).uniform(-0.5, 0.5, (60, 2)):
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        np.testing.assert_allclose(oa, ob, atol=2e-4)
        assert ra == pytest.approx(rb, rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("lat", [0, 1, 4])
def test_camera_latency_of_any_number_of_frames(lat):
    env = MagNavEnv(overrides={"plant.sensor.latency_frames": lat, "plant.sensor.position_noise": 0.0,
                               "observation.history_frames": [2]})
    obs, _ = env.reset(seed=0)
    xs = [env.core.state[0, P.S_X]] * (lat + 3)  # the MO rested at x0 before t = 0
    for _ in range(45):
        obs, _, _, _, info = env.step(np.array([0.15, 0.0], np.float32))
        xs.append(info["state"][P.S_X])
        assert env.layout.get(obs, "x_cam") == pytest.approx(xs[-1 - lat], abs=1e-8)
        assert env.layout.get(obs, "dx_cam_2") == pytest.approx(xs[-1 - lat] - xs[-3 - lat], abs=2e-8)
    d = max(lat, 1)
    assert max(abs(xs[k] - xs[k - d]) for k in range(d, len(xs))) > 1e-4  # the MO moved: the delay shows


def test_sensing_randomised_per_episode_latency_drawn_as_integers():
    over = {"randomization.perturbations": [
        {"param": "sensor.latency_frames", "mode": "absolute", "distribution": "uniform", "loc": 1.0,
         "sigma": 1.49, "minimum": 0, "maximum": 2},
        {"param": "sensor.position_noise", "mode": "scale", "distribution": "uniform", "sigma": 0.5}]}
    venv = MagNavVectorEnv(64, overrides=over)
    venv.reset(seed=0)
    lats = venv.core._lat.copy()
    assert set(lats.tolist()) == {0, 1, 2} and venv.core.cam.shape[1] == 3
    sig = venv.core._sigma[:, 0]
    assert np.all((sig >= 2.5e-5 - 1e-12) & (sig <= 7.5e-5 + 1e-12)) and np.ptp(sig) > 1e-5
    for i in range(3):
        assert venv.core.params[i].sensor.latency_frames == lats[i]
    with pytest.raises(ValueError, match="maximum <= 300"):
        MagNavEnv(overrides={"randomization.perturbations": [{"param": "sensor.latency_frames",
                                                              "mode": "offset", "sigma": 1.0}]})


def test_latency_out_of_range_is_refused():
    with pytest.raises((ValueError, ParameterError), match="latency_frames"):
        MagNavEnv(overrides={"plant.sensor.latency_frames": 301})
    with pytest.raises((ValueError, ParameterError), match="latency_frames"):
        MagNavEnv(overrides={"plant.sensor.latency_frames": 1.5})


def test_scripted_policies_refuse_the_relative_frame():
    from magnav_gym.controllers import make_policy

    env = MagNavEnv(overrides=REL)
    with pytest.raises(ValueError, match="observation.frame: absolute"):
        make_policy("mode1", env.config)


def test_losing_the_mo_costs_the_frames_not_run():
    env = MagNavEnv(overrides={"reward.lost_weight": 2.0, "termination.lost_distance": 0.005})
    env.reset(seed=0)
    k = 0
    while True:
        k += 1
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))  # magnet runs off to +60 mm
        if term or trunc:
            break
        assert info["reward/lost"] == 0.0
    assert term and info["lost"]
    assert info["reward/lost"] == pytest.approx(-2.0 * (env.core.max_frames - k))
    assert r == pytest.approx(sum(info[f"reward/{t}"] for t in TERMS))
