"""MagNav-v0 through gym.make: API conformance, determinism, reward bookkeeping, bad input."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import magnav_gym  # noqa: F401
from magnav_gym.envs.magnav_env import MagNavEnv
from magnav_gym.envs.reward import TERMS


def _rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(np.concatenate([obs, [r], info["state"]]))
        if term or trunc:
            break
    return out


def test_gymnasium_check_env():
    env = gym.make("MagNav-v0")
    check_env(env.unwrapped, skip_render_check=True)


def test_sb3_check_env():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check

    sb3_check(MagNavEnv(), warn=True)


def test_readme_snippet():
    env = gym.make("MagNav-v0")
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
    assert np.isfinite(r)


def test_same_seed_same_trajectory_and_different_seed_differs():
    acts = np.random.default_rng(3).uniform(-0.4, 0.4, (60, 2)).astype(np.float32)
    a = _rollout(gym.make("MagNav-v0"), 11, acts)
    b = _rollout(gym.make("MagNav-v0"), 11, acts)
    c = _rollout(gym.make("MagNav-v0"), 12, acts)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_reward_is_sum_of_named_terms_and_info_keys():
    env = gym.make("MagNav-v0")
    env.reset(seed=1)
    for a in np.random.default_rng(0).uniform(-0.3, 0.3, (30, 2)):
        _, r, term, trunc, info = env.step(a.astype(np.float32))
        assert r == pytest.approx(sum(info[f"reward/{t}"] for t in TERMS), rel=1e-12, abs=1e-12)
        for key in ("cost", "normal_force", "regime", "state", "step_log", "x_ref"):
            assert key in info
        assert info["cost"] >= 0 and info["normal_force"] > 0
        if term or trunc:
            break


def test_tracking_power_one_is_the_root_of_the_mean_square_term():
    acts = np.random.default_rng(5).uniform(-0.3, 0.3, (25, 2)).astype(np.float32)
    infos = {}
    for power in (2.0, 1.0):
        env = gym.make("MagNav-v0", overrides={"reward.tracking_power": power, "reward.tracking_weight": 1.5})
        env.reset(seed=4)
        infos[power] = [env.step(a)[4] for a in acts]
    for sq, rt in zip(infos[2.0], infos[1.0]):
        assert np.array_equal(sq["state"], rt["state"])  # the reward's shape never touches the plant
        assert sq["reward/tracking"] < 0
        assert rt["reward/tracking"] == pytest.approx(-1.5 * np.sqrt(-sq["reward/tracking"] / 1.5), rel=1e-12)
        assert rt["reward/normal_force"] == sq["reward/normal_force"]
    with pytest.raises(ValueError, match="tracking_power"):
        gym.make("MagNav-v0", overrides={"reward.tracking_power": 0.0})


def test_cost_positive_only_above_limit():
    env = gym.make("MagNav-v0", overrides={"reward.normal_limit": 1e-6})  # below the ~2 uN of tilt 0
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(2, np.float32))
    assert info["cost"] > 0
    env = gym.make("MagNav-v0")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(2, np.float32))
    assert info["cost"] == 0.0


def test_horizon_truncates_and_reports_metrics():
    env = gym.make("MagNav-v0", overrides={"scenario.horizon": 1.0})
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        steps += 1
        if term or trunc:
            break
    assert trunc and not term and steps == 30
    assert set(info["metrics"]) >= {"Er", "ErMax", "In", "NMax", "N_rms"}
    assert info["metrics"]["In"] <= info["metrics"]["NMax"] ** 2 * info["metrics"]["T"] * (1 + 1e-12)


def test_lost_mo_terminates():
    env = gym.make("MagNav-v0")
    env.reset(seed=0, options={"x_m0": 0.015})
    _, _, term, _, info = env.step(np.array([0.25, 0.0], np.float32))  # held 15 mm away: still pulled
    assert not term and not info["lost"]
    env.reset(seed=0, options={"x_m0": 0.025})
    _, _, term, trunc, info = env.step(np.array([0.025 / 0.06, 0.0], np.float32))
    assert term and not trunc and info["lost"]


def test_pickle_roundtrip_continues_identically():
    env = gym.make("MagNav-v0")
    env.reset(seed=5)
    for _ in range(5):
        env.step(np.array([0.1, 0.2], np.float32))
    clone = pickle.loads(pickle.dumps(env))
    a = env.step(np.array([0.05, -0.1], np.float32))
    b = clone.step(np.array([0.05, -0.1], np.float32))
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises(bad):
    env = gym.make("MagNav-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.array([0.0, bad], np.float32))


def test_out_of_range_action_is_clipped():
    e1, e2 = MagNavEnv(), MagNavEnv()
    e1.reset(seed=0)
    e2.reset(seed=0)
    o1 = e1.step(np.array([5.0, -7.0]))
    o2 = e2.step(np.array([1.0, -1.0]))
    assert np.array_equal(o1[0], o2[0])
    assert np.allclose(e1.core.command, [[0.06, -np.pi / 2]])


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        MagNavEnv().step(np.zeros(2))


def test_fixed_perturbation_replays_trial():
    env = MagNavEnv()
    env.reset(seed=42)
    pert = env.perturbation  # an attribute: the reset info holds only keys the step info has
    drawn = env.unwrapped.config.randomization.perturbations
    assert len(drawn) == 4 and set(pert) == {d.param for d in drawn}  # Table 1's four perturbed parameters
    other_env = MagNavEnv()
    other_env.reset(seed=43)
    assert all(pert[k] != other_env.perturbation[k] for k in pert)  # drawn per episode seed, not fixed
    traj1 = [env.step(np.array([0.2, 0.1]))[0] for _ in range(20)]
    env2 = MagNavEnv(overrides={"randomization.enabled": False})
    env2.reset(seed=42, options={"perturbation": pert})
    traj2 = [env2.step(np.array([0.2, 0.1]))[0] for _ in range(20)]
    assert env2.perturbation == pert
    assert all(np.array_equal(a, b) for a, b in zip(traj1, traj2))


def test_unknown_reset_option_rejected():
    env = MagNavEnv()
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(seed=0, options={"perturbaton": {}})


def test_observation_layout_named_and_physical():
    env = MagNavEnv()
    obs, _ = env.reset(seed=0)
    lay = env.layout
    for _ in range(30):
        obs, *_ = env.step(np.array([0.1, 0.5]))
    s = env.core.state[0]
    assert lay.get(obs, "x_m") == pytest.approx(s[6], abs=1e-6)
    assert lay.get(obs, "theta_m") == pytest.approx(s[9], abs=1e-6)
    assert abs(lay.get(obs, "x_cam") - s[0]) < 5 * 5e-5
    assert lay.get(obs, "prev_action_theta") == pytest.approx(0.5)
    t = 30 / 30.0
    assert lay.get(obs, "x_ref") == pytest.approx(0.018 * np.sin(np.pi / 2 * t), abs=1e-6)


def test_latency_option_delays_camera():
    env = MagNavEnv(overrides={"plant.sensor.latency_frames": 1, "plant.sensor.position_noise": 0.0})
    env.reset(seed=0)
    xs = []
    for _ in range(40):
        obs, _, _, _, info = env.step(np.array([0.1, 0.0]))
        xs.append((env.layout.get(obs, "x_cam"), info["state"][0]))
    assert all(abs(xs[k][0] - xs[k - 1][1]) < 1e-8 for k in range(1, len(xs)))  # float32 obs
    assert max(abs(xs[k][0] - xs[k][1]) for k in range(len(xs))) > 1e-4  # really one frame old


def test_incremental_actions():
    env = MagNavEnv(overrides={"action.mode": "incremental"})
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([1.0, 0.5]))
    assert np.allclose(env.core.command, [[3 * 0.004, 3 * 0.5 * 8 / 30]])


def test_scenario_presets_and_random_reference():
    for name in ("mc", "sim", "bench", "random"):
        env = MagNavEnv(scenario=name)
        obs, info = env.reset(seed=0)
        assert np.isfinite(obs).all()
    e1, e2 = MagNavEnv(scenario="random"), MagNavEnv(scenario="random")
    e1.reset(seed=1)
    e2.reset(seed=2)
    r1, r2 = e1.reference, e2.reference
    assert not np.array_equal(r1, r2)


def test_profile_r_runs():
    env = MagNavEnv(profile="R")
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.zeros(2))
    assert info["normal_force"] > 1e-4 and np.isfinite(r)


def test_render_rgb_array_draws_the_envs_own_state():
    """The frame is the renderer's drawing of the env's current state: it follows the magnet as it moves."""
    from magnav_gym.envs import render

    env = gym.make("MagNav-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    first = env.render()
    assert first.shape == (360, 640, 3) and first.dtype == np.uint8
    magnet = np.all(first == np.asarray(render.NORTH_COLOR, np.uint8), axis=-1)
    assert magnet.sum() > 50  # the magnet is drawn
    col0 = np.nonzero(magnet)[1].mean()
    for _ in range(15):  # the magnet's x setpoint at +0.5 of its travel: it moves right on the screen
        env.step(np.array([0.5, 0.0], np.float32))
    second = env.render()
    col1 = np.nonzero(np.all(second == np.asarray(render.NORTH_COLOR, np.uint8), axis=-1))[1].mean()
    assert col1 > col0 + 5 and not np.array_equal(first, second)


def test_record_video_wrapper_writes_a_file(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("MagNav-v0", render_mode="rgb_array", overrides={"scenario.horizon": 0.5}),
                      str(tmp_path / "videos"), episode_trigger=lambda k: True, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.array([0.1, 0.3], np.float32))
        done = term or trunc
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000
