"""MagNav-Lumen env (issue 23): spaces, API checkers, seeding, reward terms, actions, episode end, the 1-D
reduction, config strictness, registration and the frame."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import magnav_gym  # noqa: F401 - registers the ids
from magnav_gym.config import ConfigError, load_yaml
from magnav_gym.envs.lumen_env import METRIC_KEYS, TERMS, MagNavLumenEnv
from magnav_gym.params import UserInputError
from magnav_gym.physics import lumen_plant as LP
from magnav_gym.registration import LUMEN_TASKS

IDS = sorted(LUMEN_TASKS)
QUIET = {"plant.sensor.position_noise": 0.0}
STRAIGHT = {"centerline": [[-0.055, 0.0], [0.055, 0.0]], "width": 0.004}


def _run(env, seed, n, action_seed=0):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(n):
        obs, r, te, tr, info = env.step(rng.uniform(-0.3, 0.3, 4).astype(np.float32))
        out.append(np.append(obs, [r, info["state"][LP.S_X], info["state"][LP.S_Y]]))
        if te or tr:
            break
    return out


@pytest.mark.parametrize("env_id", IDS)
def test_checkers_pass(env_id):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gym_check(env.unwrapped, skip_render_check=True)
        sb3_check(env.unwrapped, warn=False)
    assert env.observation_space.shape == (len(env.unwrapped.layout),)
    assert env.action_space.shape == (4,)


@pytest.mark.parametrize("env_id", IDS)
def test_registered_limit_is_the_horizon(env_id):
    path, steps = LUMEN_TASKS[env_id]
    cfg = load_yaml(path)
    assert steps == round(cfg["task"]["horizon"] * 30)
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == env.unwrapped.max_frames == steps


def test_same_seed_same_trajectory_and_unseeded_resets_follow_the_seed():
    a, b = MagNavLumenEnv(overrides={"task.family": "sbend"}), MagNavLumenEnv(overrides={"task.family": "sbend"})
    ra, rb = _run(a, 7, 40), _run(b, 7, 40)
    assert len(ra) == len(rb) and all(np.array_equal(x, y) for x, y in zip(ra, rb))
    rc = _run(a, 8, 5)
    assert not np.array_equal(ra[0], rc[0])  # another seed, another lumen
    a.reset(seed=3)
    o1, _ = a.reset()
    b.reset(seed=3)
    o2, _ = b.reset()
    assert np.array_equal(o1, o2)


def test_reward_is_the_sum_of_its_terms_and_cost_counts_both_loads():
    env = MagNavLumenEnv(overrides={"task.family": "arc"})
    env.reset(seed=2)
    rng = np.random.default_rng(1)
    side_seen = False
    for _ in range(60):
        _, r, te, tr, info = env.step(rng.uniform(-1, 1, 4))
        terms = [info[f"reward/{k}"] for k in TERMS]
        assert r == pytest.approx(float(sum(terms)), rel=1e-12, abs=1e-12)
        assert all(t <= 0 for t in terms) and info["cost"] >= 0
        side_seen |= info["side_force"] > 0 and info["reward/side_wall"] < 0
        if te or tr:
            break
    assert side_seen, "random actions in an arc should push the MO against a side wall at least once"


def test_actions_nonfinite_refused_out_of_range_clipped():
    env = MagNavLumenEnv(overrides=QUIET)
    env.reset(seed=0)
    state = env.state.copy()
    for bad in ([np.nan, 0, 0, 0], [0, 0, np.inf, 0]):
        with pytest.raises(UserInputError, match="non-finite"):
            env.step(np.array(bad))
    with pytest.raises(UserInputError, match="shape"):
        env.step(np.zeros(3))
    assert np.array_equal(env.state, state)
    e1, e2 = MagNavLumenEnv(overrides=QUIET), MagNavLumenEnv(overrides=QUIET)
    e1.reset(seed=0)
    e2.reset(seed=0)
    o1 = e1.step(np.array([3.0, -7.0, 0.2, 2.0]))[0]
    o2 = e2.step(np.array([1.0, -1.0, 0.2, 1.0]))[0]
    assert np.array_equal(o1, o2)
    assert np.allclose(e1.command[0], [0.06, -0.06, 0.2 * math.pi, math.pi / 2])


def test_incremental_mode_steps_the_setpoints():
    env = MagNavLumenEnv(overrides={"action.mode": "incremental", **QUIET})
    env.reset(seed=0)
    c0 = env.command[0].copy()
    env.step(np.array([1.0, -0.5, 0.0, 1.0]))
    assert np.allclose(env.command[0] - c0, [0.004, -0.002, 0.0, 0.267])


def test_straight_lumen_follows_the_1d_env():
    """y_m = 0, psi = 0, no noise, the exact force: the MO's x is MagNav-v0's (the plants agree,
    tests/test_lumen_plant.py) and its y stays 0."""
    from magnav_gym.envs.magnav_env import MagNavEnv
    from magnav_gym.physics import plant as P

    exact = {"plant.numerics.force_model": "exact", **QUIET}
    v0 = MagNavEnv(overrides={"randomization.enabled": False, **exact})
    # a sine reference around the route's midpoint x = 0: the MO starts where MagNav-v0's does
    le = MagNavLumenEnv(overrides={"task.lumen": STRAIGHT, "task.reference.kind": "sine",
                                   "task.goal_tolerance": 1e-4, **exact})
    v0.reset(seed=0)
    _, info = le.reset(seed=0)
    assert abs(info["state"][LP.S_X]) < 1e-15 and info["state"][LP.S_PSI] == 0.0
    err = 0.0
    for k in range(150):
        t = k / 30
        ax, ath = 0.25 * math.sin(1.3 * t), 0.6 * math.sin(0.9 * t) + 0.3
        _, _, te0, _, i0 = v0.step(np.array([ax, ath], np.float32))
        _, _, te1, _, i1 = le.step(np.array([ax, 0.0, 0.0, ath], np.float32))
        err = max(err, abs(i0["state"][P.S_X] - i1["state"][LP.S_X]), abs(i1["state"][LP.S_Y]))
        assert i1["normal_force"] == pytest.approx(i0["normal_force"], rel=1e-9)
        assert not (te0 or te1)
    assert err < 1e-9


def test_losing_the_mo_terminates_with_the_lost_penalty_and_metrics():
    env = MagNavLumenEnv(overrides={"task.lumen": STRAIGHT, **QUIET})
    env.reset(seed=0)
    for _ in range(200):
        _, r, te, tr, info = env.step(np.array([1.0, 1.0, 0.0, 0.0]))  # the magnet runs off to a corner
        if te or tr:
            break
    assert te and info["lost"] and not info["success"]
    frames_left = env.max_frames - env.frame
    assert info["reward/lost"] == pytest.approx(-10.0 * frames_left)
    m = info["metrics"]
    assert set(m) == set(METRIC_KEYS) and m["success"] == 0.0 and 0.0 <= m["progress"] <= 1.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))


def test_branch_task_draws_its_target_per_episode():
    env = gym.make("MagNav-Lumen-Branch-v0")
    targets = set()
    for s in range(12):
        env.reset(seed=s)
        targets.add(env.unwrapped.lumen.target)
    assert "main" in targets and targets - {"main"}  # the main daughter or the branch (named left / right)


def test_strict_config_and_bad_lumens():
    with pytest.raises(ConfigError, match="famly"):
        MagNavLumenEnv(overrides={"task.famly": "arc"})
    with pytest.raises(ConfigError, match="travel"):
        MagNavLumenEnv(overrides={"task.lumen": {"centerline": [[-0.05, 0.0], [0.08, 0.0]], "width": 0.004}})
    with pytest.raises(ConfigError, match="walls"):
        MagNavLumenEnv(overrides={"observation.walls": "lumen"})
    with pytest.raises(ConfigError, match="not both"):
        MagNavLumenEnv(overrides={"task.lumen": STRAIGHT, "task.lumen_file": "configs/lumens/arc.yaml"})
    env = MagNavLumenEnv(overrides={"task.lumen_file": "configs/lumens/arc.yaml"})
    env.reset(seed=0)
    assert env.lumen.width == 0.004
    with pytest.raises(UserInputError, match="horizon"):
        MagNavLumenEnv(overrides={"task.family": "arc", "task.horizon": 2.0}).reset(seed=0)


def test_observation_layout_names_the_entries():
    env = MagNavLumenEnv(overrides={"task.lumen": STRAIGHT, **QUIET})
    obs, info = env.reset(seed=0)
    lay = env.layout
    si = lay.unscale(obs)
    s = info["state"]
    assert si[lay.index["x_cam"]] == pytest.approx(s[LP.S_X], abs=1e-7)
    assert si[lay.index["psi_m"]] == pytest.approx(s[LP.S_PSI], abs=1e-6)
    assert si[lay.index["wall_left"]] == pytest.approx(0.002, abs=1e-6)
    assert si[lay.index["heading_cos"]] == pytest.approx(1.0)
    assert len(set(lay.names)) == len(lay) == env.observation_space.shape[0]


def test_render_frame_shape_and_it_follows_the_magnet():
    env = MagNavLumenEnv(overrides={"task.lumen": STRAIGHT, **QUIET}, render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    assert f0.shape == (480, 640, 3) and f0.dtype == np.uint8
    for _ in range(10):
        env.step(np.array([0.2, 0.0, 0.5, 0.3]))
    f1 = env.render()
    assert f1.shape == f0.shape and np.count_nonzero(np.any(f0 != f1, axis=2)) > 200


@pytest.mark.parametrize("env_id", ["MagNav-Lumen-Straight-v0", "MagNav-Lumen-Branch-v0"])
def test_mode1_on_the_path_reaches_the_target(env_id):
    from magnav_gym.controllers.lumen_modes import LumenMode1, run_episodes

    env = gym.make(env_id)
    rows = run_episodes(env, LumenMode1(env), 2, seed=0)
    assert all(r["success"] == 1.0 and r["progress"] == 1.0 and not r["lost"] for r in rows)
    assert all(r["Er"] < 3e-3 and r["steps"] < env.spec.max_episode_steps for r in rows)


def test_mode1_protocol_state_and_episode_start():
    from magnav_gym.controllers.lumen_modes import LumenMode1

    env = MagNavLumenEnv(overrides={"task.family": "arc", **QUIET})
    pol = LumenMode1(env)
    obs, _ = env.reset(seed=0)
    a, st = pol.predict(obs, None, np.array([True]))
    assert a.shape == (4,) and a.dtype == np.float32 and st.shape == (1, 2)
    a2, st2 = pol.predict(np.stack([obs, obs]), np.vstack([st, st]), np.array([True, False]))
    assert a2.shape == (2, 4) and np.array_equal(st2[0], st[0]) and np.allclose(st2[1], 2 * st[0])
    with pytest.raises(UserInputError, match="state"):
        pol.predict(obs, np.zeros((1, 3)))
    with pytest.raises(UserInputError, match="absolute"):
        LumenMode1(MagNavLumenEnv(overrides={"action.mode": "incremental"}))


def test_camera_latency_and_noise():
    env = MagNavLumenEnv(overrides={"task.lumen": STRAIGHT, "plant.sensor.latency_frames": 2, **QUIET})
    obs, info = env.reset(seed=0)
    lay = env.layout
    true = [info["state"][[LP.S_X, LP.S_Y]]] * 3  # the MO rested at its start before t = 0
    for k in range(30):
        obs, *_, info = env.step(np.array([0.1 * math.sin(0.3 * k), 0.02, 0.0, 0.3]))
        true.append(info["state"][[LP.S_X, LP.S_Y]])
        seen = lay.unscale(obs)[[lay.index["x_cam"], lay.index["y_cam"]]]
        assert np.allclose(seen, true[-3], atol=1e-8, rtol=0)
    noisy = MagNavLumenEnv(overrides={"task.lumen": STRAIGHT})
    noisy.reset(seed=1)
    err = []
    for _ in range(200):
        obs, *_, info = noisy.step(np.array([0.0, 0.0, 0.0, 0.0]))
        err.append(noisy.layout.unscale(obs)[[0, 1]] - info["state"][[LP.S_X, LP.S_Y]])
    assert np.std(err, axis=0) == pytest.approx([5e-5, 5e-5], rel=0.2)


@pytest.mark.slow
def test_record_video_writes_an_episode(tmp_path):
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("MagNav-Lumen-Arc-v0", render_mode="rgb_array"), str(tmp_path / "v"),
                      episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    for _ in range(30):
        env.step(np.zeros(4, np.float32))
    env.close()
    videos = list((tmp_path / "v").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_leaving_the_lumen_by_its_open_end_is_lost():
    env = MagNavLumenEnv(overrides={"task.lumen": {"centerline": [[-0.02, 0.0], [0.02, 0.0]], "width": 0.004},
                                    **QUIET})
    _, info = env.reset(seed=0)
    assert info["state"][LP.S_X] == pytest.approx(-0.016)  # 4 mm (the reference margin) into the route
    for k in range(400):  # the magnet creeps back past the route's start, the MO follows it out
        _, _, te, tr, info = env.step(np.array([(-0.016 - 5e-5 * k) / 0.06, 0.0, 0.0, 0.0]))
        if te or tr:
            break
    s = info["state"]
    assert te and info["lost"] and info["along"] < 0.0
    assert math.hypot(s[LP.S_X] - s[LP.S_X_M], s[LP.S_Y] - s[LP.S_Y_M]) < 0.02  # not lost by distance


SHORT = {"task.family": "arc", "task.reference.kind": "sine", "task.horizon": 0.5}  # 15-frame episodes


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_vector_env_equals_single_envs_across_autoreset(mode):
    from gymnasium.vector import AutoresetMode

    from magnav_gym.envs.lumen_vector_env import MagNavLumenVectorEnv

    n = 3
    vec = MagNavLumenVectorEnv(n, overrides=SHORT, autoreset_mode=mode)
    singles = [MagNavLumenEnv(overrides=SHORT) for _ in range(n)]
    vo, _ = vec.reset(seed=10)
    for i, e in enumerate(singles):
        assert np.array_equal(vo[i], e.reset(seed=10 + i)[0])
    rng = np.random.default_rng(0)
    pending = np.zeros(n, dtype=bool)
    ends = 0
    for _ in range(40):
        act = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
        vo, vr, vt, vtr, vinfo = vec.step(act)
        for i, e in enumerate(singles):
            if pending[i]:  # NEXT_STEP: this step is env i's reset
                o, _ = e.reset()
                assert np.array_equal(vo[i], o) and vr[i] == 0.0 and not (vt[i] or vtr[i])
                pending[i] = False
                continue
            o, r, te, tr, info = e.step(act[i])
            assert vr[i] == r and vt[i] == te and vtr[i] == tr
            if te or tr:
                ends += 1
                assert vinfo["_metrics"][i]
                assert all(vinfo["metrics"][k][i] == v or (np.isnan(v) and np.isnan(vinfo["metrics"][k][i]))
                           for k, v in info["metrics"].items())
                if mode == AutoresetMode.SAME_STEP.value:
                    assert np.array_equal(vinfo["final_obs"][i], o)
                    assert np.array_equal(vo[i], e.reset()[0])
                else:
                    assert np.array_equal(vo[i], o)
                    pending[i] = True
            else:
                assert np.array_equal(vo[i], o)
    assert ends >= n  # every env went through at least one autoreset


def test_make_vec_builds_the_native_vector_env():
    vec = gym.make_vec("MagNav-Lumen-Arc-v0", num_envs=2, vectorization_mode="vector_entry_point")
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (2, vec.single_observation_space.shape[0])
    obs, r, te, tr, info = vec.step(np.zeros((2, 4), np.float32))
    assert r.shape == (2,) and np.all(np.isfinite(obs)) and info["_reward/tracking"].all()
    assert vec.get_attr("lumens")[0] is not vec.get_attr("lumens")[1]
    with pytest.raises(UserInputError, match="non-finite"):
        vec.step(np.full((2, 4), np.nan))


def test_reset_info_keys_are_step_info_keys():
    """torchrl's GymEnv fixes its info spec at reset: a key only reset has breaks its first autoreset."""
    env = gym.make("MagNav-Lumen-Branch-v0")
    _, info0 = env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(4, np.float32))
    assert set(info0) <= set(info) and set(info0) == {"state"}
    assert env.unwrapped.lumen.target and env.unwrapped.row.shape and env.unwrapped.goal.shape == (2,)
