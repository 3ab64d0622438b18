"""The path baselines of MagNav-Lumen (controllers/lumen_modes.py): LumenMode2 and LumenMode3's protocol, state,
refusals, gains files, yaw choice, and what they do in a short straight lumen."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import magnav_gym  # noqa: F401 - registers the ids
from magnav_gym.config import ConfigError
from magnav_gym.controllers import lumen_modes as LM
from magnav_gym.controllers.gains import load_preset
from magnav_gym.envs.lumen_env import MagNavLumenEnv
from magnav_gym.params import UserInputError, force_scale
from magnav_gym.physics import lumen_plant as LP

# a 50 mm straight lumen along x and a 10 s horizon: the reference covers its 42 mm in <= 9 s
SHORT = {"task.lumen": {"centerline": [[-0.025, 0.0], [0.025, 0.0]], "width": 0.004}, "task.horizon": 10.0}
MODES = (LM.LumenMode2, LM.LumenMode3)


@pytest.fixture(scope="module")
def env():
    return MagNavLumenEnv(overrides=SHORT)


def _episode(env, pol, seed=0):
    """Frames of one episode: (t, N_max of the frame, |MO - reference|), and the final info."""
    obs, _ = env.reset(seed=seed)
    st, start, rows = None, np.ones(1, dtype=bool), []
    while True:
        a, st = pol.predict(obs, st, start)
        start[:] = False
        obs, _, te, tr, info = env.step(a)
        s = info["state"]
        rows.append((s[LP.S_T], info["step_log"][LP.D_N_MAX],
                     math.hypot(s[LP.S_X] - info["ref"][0], s[LP.S_Y] - info["ref"][1])))
        if te or tr:
            return np.array(rows), info


@pytest.mark.parametrize("cls", MODES)
def test_protocol_shapes_and_batch_rows(env, cls):
    pol = cls(env)
    obs, _ = env.reset(seed=1)
    a, st = pol.predict(obs, None, np.array([True]), True)
    assert a.shape == (4,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)
    assert st.shape == (1, LM.STATE_SIZE)
    a2, st2 = pol.predict(np.stack([obs, obs, obs]), None, None)
    assert a2.shape == (3, 4) and st2.shape == (3, LM.STATE_SIZE)
    assert np.array_equal(a2[0], a) and np.array_equal(a2[2], a)  # rows are independent envs


@pytest.mark.parametrize("cls", MODES)
def test_episode_start_resets_that_row_only(env, cls):
    pol = cls(env)
    obs, _ = env.reset(seed=2)
    a0, st0 = pol.predict(obs, None, np.array([True]))
    obs1, *_ = env.step(a0)
    _, st1 = pol.predict(obs1, st0, np.array([False]))
    a, st = pol.predict(np.stack([obs, obs]), np.vstack([st1, st1]), np.array([True, False]))
    assert np.array_equal(st[0], st0[0], equal_nan=True) and np.array_equal(a[0], a0)  # a fresh start from the same frame
    assert st[1, LM._CNT_X] == 3 and st[0, LM._CNT_X] == 1  # the other row kept its buffer


@pytest.mark.parametrize("cls", MODES)
def test_refusals(env, cls):
    with pytest.raises(UserInputError, match="MagNav-Lumen env"):
        cls(gym.make("MagNav-v0"))
    with pytest.raises(UserInputError, match="absolute"):
        cls(MagNavLumenEnv(overrides={"action.mode": "incremental", **SHORT}))
    pol = cls(env)
    obs, _ = env.reset(seed=0)
    with pytest.raises(UserInputError, match="state has shape"):
        pol.predict(obs, np.zeros((1, 3)))
    bad = pol.initial_state(1)
    bad[0, LM._SIGN] = 0.5
    with pytest.raises(UserInputError, match="is not a"):
        pol.predict(obs, bad)
    with pytest.raises(UserInputError, match="observation has shape"):
        pol.predict(obs[:-1])
    with pytest.raises(UserInputError, match="non-finite"):
        pol.predict(np.where(np.arange(len(obs)) == 3, np.nan, obs))
    with pytest.raises(UserInputError, match="episode_start"):
        pol.predict(obs, None, np.array([True, False]))
    with pytest.raises(UserInputError, match="unknown gain"):
        cls(env, k_q=1.0)


def test_gains_come_from_the_1d_presets_and_the_lumen_files(env):
    m2, m3 = LM.LumenMode2(env), LM.LumenMode3(env)
    s = force_scale(env.config.plant)
    g2, g3 = load_preset("mode2"), load_preset("mode3")
    assert (m2.k_p, m2.k_i, m2.k_d, m2.k_f) == (g2.k_p * s, g2.k_i * s, g2.k_d * s, g2.k_f)
    assert math.degrees(m2.theta_2) == pytest.approx(58.0, abs=0.6)
    assert m3.n_star == pytest.approx(g3.n_star * s) and m3.k_p == g3.k_p * s
    assert m2.lumen_gains == LM.load_lumen_gains(LM.lumen_preset_path("lumen-mode2"))
    assert LM.LumenMode2(env, k_p=1e-5, k_cross=2e-4).k_p == 1e-5 * s  # single gains overridden
    assert LM.LumenMode2(env, k_cross=2e-4).k_cross == 2e-4 * s
    with pytest.raises(UserInputError, match="lumen-mode3 controller"):
        LM.LumenMode2(env, gains=LM.lumen_preset_path("lumen-mode3"))
    wrong = LM.load_lumen_gains(LM.lumen_preset_path("lumen-mode2"))
    with pytest.raises(UserInputError, match="mode3 preset"):
        LM.LumenMode2(env, gains=type(wrong)(**{**wrong.__dict__, "along": "mode3"}))


def test_lumen_gains_files_are_strict(tmp_path):
    text = LM.lumen_preset_path("lumen-mode2").read_text()
    cases = {"unknown": (text + "k_crosss: 1.0\n", "k_crosss"),
             "missing": (text.replace("yaw_tol: 0.1", ""), "yaw_tol"),
             "negative": (text.replace("k_cross: 1.0e-4", "k_cross: -1.0e-4"), "k_cross"),
             "kind": (text.replace("controller: lumen-mode2", "controller: mode2"), "controller")}
    for name, (body, word) in cases.items():
        f = tmp_path / f"{name}.yaml"
        f.write_text(body)
        with pytest.raises(ConfigError, match=word):
            LM.load_lumen_gains(f)


def test_start_yaw_leaves_room_on_the_side_the_route_turns(env):
    pol = LM.LumenMode2(env)
    lay = env.layout
    obs, _ = env.reset(seed=0)
    o = np.stack([obs.copy(), obs.copy(), obs.copy()])
    head = math.radians(60.0)
    o[:, lay.index["heading_cos"]], o[:, lay.index["heading_sin"]] = math.cos(head), math.sin(head)
    o[:, lay.index["psi_m"]] = head / lay.scales[lay.index["psi_m"]]  # the magnet yawed along it, flat
    k = [n for n in lay.names if n.startswith("dir_sin_")][-1]  # the farthest look-ahead
    kc = "dir_cos_" + k[len("dir_sin_"):]
    for row, turn in enumerate((0.4, -0.4, 0.0)):  # left, right, straight ahead
        o[row, lay.index[kc]], o[row, lay.index[k]] = math.cos(turn), math.sin(turn)
    _, st = pol.predict(o, None, np.ones(3, dtype=bool))
    # left: the heading - pi (psi* = -120 deg, tilt negated); right and straight: the heading itself
    assert np.degrees(st[:, LM._PSI]) == pytest.approx([-120.0, 60.0, 60.0])
    assert list(st[:, LM._SIGN]) == [-1.0, 1.0, 1.0] and list(st[:, LM._PHASE]) == [LM.ALIGN, LM.TILT, LM.TILT]


def test_yaw_turns_by_pi_and_flips_the_tilt_at_the_end_of_the_range(env):
    pol = LM.LumenMode2(env)
    st = pol.initial_state(2)
    st[:, LM._SIGN], st[:, LM._PHASE] = 1.0, LM.RUN
    st[:, LM._PSI] = math.radians(175.0)
    head = np.radians([179.0, -178.0])  # the second has passed +180 deg (the range's end)
    prev = st.copy()
    pol._yaw(st, head, None, None)
    assert np.degrees(st[:, LM._PSI]) == pytest.approx([179.0, 2.0])
    assert list(st[:, LM._SIGN]) == [1.0, -1.0] and list(st[:, LM._PHASE]) == [LM.RUN, LM.ALIGN]
    assert list(pol.turned(prev, st)) == [False, True]  # what run_episodes counts as a turn
    assert not pol.turned(pol.initial_state(1), st[1:]).any()  # the start's choice is not one


# measured on seed 0 (seeds 1 and 2 alike): after the start-up (t > 1 s) mode 2 stays within 0.33 mm of the
# reference (Er 0.12 mm; mode 1: 2.9 mm, Er 1.6 mm) at a peak load of 1.77 uN; mode 3 within 2.2 mm (Er 0.74 mm)
# at a peak load of 0.91 uN (its N*: 0.8 uN)
def test_mode2_tracks_the_reference_in_a_straight_lumen(env):
    rows, info = _episode(env, LM.LumenMode2(env))
    late = rows[:, 0] > 1.0
    assert info["success"] and not info["lost"]
    assert rows[late, 2].max() < 0.6e-3
    assert info["metrics"]["Er"] < 0.25e-3
    assert rows[late, 1].max() < 1.95e-6  # the 58 deg branch's peak load is 1.91 uN


def test_mode3_keeps_the_floor_load_near_its_target(env):
    pol = LM.LumenMode3(env)
    rows, info = _episode(env, pol)
    late = rows[:, 0] > 1.0
    assert info["success"] and not info["lost"]
    assert rows[late, 1].max() < pol.n_star + 0.25e-6
    assert rows[late, 2].max() < 3e-3


def test_run_batch_equals_run_episodes():
    rows = LM.run_batch("MagNav-Lumen-Straight-v0", "mode3", [0, 1], overrides=SHORT)
    env = gym.make("MagNav-Lumen-Straight-v0", overrides=SHORT)
    assert rows == LM.run_episodes(env, LM.LumenMode3(env), 2, seed=0)
    assert all(set(r) >= {"Er", "NMax", "NMax_late", "lost", "steps", "success", "turns"} for r in rows)


@pytest.mark.slow
def test_main_table_runs_every_controller(capsys, tmp_path):
    assert LM.main(["--episodes", "2", "--ids", "MagNav-Lumen-Straight-v0", "--controllers", "mode1", "mode2",
                    "mode3", "--markdown", "--json", str(tmp_path / "t.json")]) == 0
    out = capsys.readouterr().out
    assert all(f"| MagNav-Lumen-Straight-v0 | {c} | 100.0% (2/2)" in out for c in ("mode1", "mode2", "mode3"))
    assert (tmp_path / "t.json").stat().st_size > 0
