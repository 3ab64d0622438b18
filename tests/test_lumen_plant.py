"""The 2-D plant of MagNav-Lumen (physics/lumen_plant.py, docs/model.md §7.7-7.12).

* Issue 23 item 9: in a straight lumen along x with y_m = 0, psi = 0 and no side contact the 2-D plant
  reproduces MagNav-v0's ``plant_step`` (both contact models, both drive models, the exact force); rotating a
  whole scene about z rotates its trajectory.
* Physical identities: the 2-D stick threshold along any direction, kinetic friction against the slip, the
  side wall (no penetration, no energy gain), the new axes' motor steady state, convergence in the substep.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from magnav_gym.params import ParameterError, UserInputError, profile, replace
from magnav_gym.physics import contact as C
from magnav_gym.physics import lumen_plant as L
from magnav_gym.physics import plant as P
from magnav_gym.physics.drive import motor_steady_speed
from magnav_gym.physics.lumen_field import lumen_h_world

EXACT = replace(profile("P"), **{"numerics.force_model": "exact"})

# MagNav-v0's state columns and their 2-D counterparts
PAIRS = [(P.S_X, L.S_X), (P.S_X_DOT, L.S_X_DOT), (P.S_Z, L.S_Z), (P.S_Z_DOT, L.S_Z_DOT), (P.S_PHI, L.S_PHI_X),
         (P.S_PHI_DOT, L.S_PHI_X_DOT), (P.S_X_M, L.S_X_M), (P.S_X_M_DOT, L.S_X_M_DOT), (P.S_I_X, L.S_I_X),
         (P.S_THETA_M, L.S_THETA_M), (P.S_THETA_M_DOT, L.S_THETA_M_DOT), (P.S_I_THETA, L.S_I_THETA)]


def _sine_commands(frames, amp=0.012, f=0.35, tilt=0.6, ft=0.23, dt=1 / 30):
    t = np.arange(frames) * dt
    return np.column_stack([amp * np.sin(2 * np.pi * f * t), tilt * np.sin(2 * np.pi * ft * t)])


def _run_both(pp, frames, lumen=None, x_ref=0.004):
    lp = L.LumenPlantParams(plant=pp)
    lum = lumen or L.straight_lumen(0.3, 0.004, start=(-0.15, 0.0))
    s1, s2 = P.initial_state(pp), L.initial_state(lp)
    ref1 = P.reference_array(1, offset=x_ref)
    ref2 = L.reference_hold(1, x_ref, 0.0)
    a, b, d1s, d2s = [], [], [], []
    for c in _sine_commands(frames):
        s1, d1 = P.plant_step(s1, c, pp, ref1)
        s2, d2 = L.lumen_plant_step(s2, [c[0], 0.0, 0.0, c[1]], lp, lum, ref2)
        a.append(s1[0])
        b.append(s2[0])
        d1s.append(d1[0])
        d2s.append(d2[0])
    return np.array(a), np.array(b), np.array(d1s), np.array(d2s)


def _rel(u, v):
    return np.max(np.abs(u - v)) / max(np.max(np.abs(u)), 1e-300)


@pytest.mark.parametrize("contact,drive", [("constraint", "dc"), ("kelvin_voigt", "dc"), ("constraint", "lag"),
                                           ("kelvin_voigt", "lag")])
def test_straight_lumen_reproduces_magnav_v0(contact, drive):
    pp = replace(EXACT, **{"contact.model": contact, "drive.model": drive})
    a, b, d1, d2 = _run_both(pp, 90)  # 3 s: rest, roll and rest again, both directions
    regimes = set(a[:, P.S_REGIME].astype(int))
    assert {C.REST, C.ROLL} <= regimes, regimes
    for i1, i2 in PAIRS:
        # each column relative to its own scale, but z' (Kelvin-Voigt) to the MO's speed: z' = -N'/k_c is a
        # k_c-stiff residue ~1e-4 of x', where the two exact forces' 2e-12 relative difference in F_z (analytic
        # Jacobian against fourth-order differences, docs/model.md §7.3) shows as ~6e-9 of z' itself
        scale = np.max(np.abs(a[:, P.S_X_DOT])) if i1 == P.S_Z_DOT else np.max(np.abs(a[:, i1]))
        err = np.max(np.abs(a[:, i1] - b[:, i2])) / max(scale, 1e-300)
        assert err <= 1e-9, (P.STATE_FIELDS[i1], err)
    np.testing.assert_array_equal(a[:, P.S_REGIME], b[:, L.S_REGIME])
    assert np.max(np.abs(b[:, L.S_Y])) < 1e-15 and np.all(b[:, L.S_Y_M] == 0) and np.all(b[:, L.S_PSI] == 0)
    for k1, k2 in ((P.D_N2_INT, L.D_N2_INT), (P.D_N_MAX, L.D_N_MAX), (P.D_E2_INT, L.D_E2_INT),
                   (P.D_REST_TIME, L.D_REST_TIME), (P.D_F_MX, L.D_F_MX), (P.D_F_MZ, L.D_F_MZ)):
        assert _rel(d1[:, k1], d2[:, k2]) <= 1e-9, (P.DIAG_FIELDS[k1], _rel(d1[:, k1], d2[:, k2]))
    assert np.all(d2[:, L.D_N_SIDE_MAX] == 0) and np.all(d2[:, L.D_SIDE_TIME] == 0)


def test_straight_lumen_with_the_tables_agrees_to_their_interpolation():
    """MagNav-v0's bilinear (dx, theta) table and the lumen's trilinear float32 table interpolate differently
    (8.6e-5 and 4.6e-4 of full scale, docs/model.md §1.4, §7.4): the trajectories agree to that order."""
    a, b, _, _ = _run_both(profile("P"), 90)
    travel = np.ptp(a[:, P.S_X])
    assert travel > 5e-3
    assert np.max(np.abs(a[:, P.S_X] - b[:, L.S_X])) < 1e-3 * travel  # measured 1.8e-4 (2.9 um of 16 mm)
    assert np.max(np.abs(b[:, L.S_Y])) < 1e-12  # the table's v = 0 mirror plane holds G_v = 0 exactly


def _arc_lumen(radius, angle, width, ds=5e-4, center=(0.0, 0.0), start=-0.5 * math.pi):
    m = int(math.ceil(radius * angle / ds)) + 1
    ph = start + np.linspace(0.0, angle, m)
    pts = np.column_stack([center[0] + radius * np.cos(ph), center[1] + radius * np.sin(ph)])
    tan = np.column_stack([-np.sin(ph), np.cos(ph)])
    return L.Lumen(pts, tan, radius * angle / (m - 1), 0.5 * width)


def _rot(a):
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def _scene(alpha, frames=60, pp=EXACT):
    """An arc lumen and a magnet moving across it (touching both walls), all turned by alpha about z."""
    R = _rot(alpha)
    base = _arc_lumen(0.03, 1.2, 0.004, center=(0.0, 0.03))
    lum = L.Lumen(base.points @ R.T, base.tangents @ R.T, base.ds, base.half_width)
    lp = L.LumenPlantParams(plant=pp)
    x0 = R @ np.array([0.0, 0.0])
    s = L.initial_state(lp, 1, xy0=x0, magnet0=(*(R @ [0.0, 0.0]), alpha, 0.0))
    out, diags = [], []
    for k in range(frames):
        t = k / 30
        xy = R @ np.array([0.012 * math.sin(2.0 * t), 0.006 * math.sin(3.1 * t)])
        s, d = L.lumen_plant_step(s, [xy[0], xy[1], alpha + 0.4 * math.sin(1.3 * t), 0.5 * math.sin(1.7 * t)],
                                  lp, lum)
        out.append(s[0].copy())
        diags.append(d[0].copy())
    return np.array(out), np.array(diags)


@pytest.mark.parametrize("pp", [EXACT, profile("P")], ids=["exact", "table"])
def test_rotating_the_scene_rotates_the_trajectory(pp):
    """The table too: it is stored in the magnet's yaw frame (measured 3e-17 m with either force)."""
    s0, d0 = _scene(0.0, pp=pp)
    assert np.max(d0[:, L.D_SIDE_TIME]) > 0  # the scene reaches a side wall
    assert np.ptp(s0[:, L.S_X]) > 2e-3 and np.ptp(s0[:, L.S_Y]) > 1e-3
    scale = np.max(np.abs(s0[:, [L.S_X, L.S_Y]]))
    vscale = np.max(np.abs(s0[:, [L.S_X_DOT, L.S_Y_DOT]]))
    for alpha in (0.7, -2.3, math.pi):
        s1, d1 = _scene(alpha, pp=pp)
        R = _rot(alpha)
        xy = s0[:, [L.S_X, L.S_Y]] @ R.T
        v = s0[:, [L.S_X_DOT, L.S_Y_DOT]] @ R.T
        assert np.max(np.abs(s1[:, [L.S_X, L.S_Y]] - xy)) <= 1e-9 * scale
        assert np.max(np.abs(s1[:, [L.S_X_DOT, L.S_Y_DOT]] - v)) <= 1e-9 * vscale
        for k in (L.D_N_MAX, L.D_N_SIDE_MAX, L.D_CROSS, L.D_ALONG):
            assert np.max(np.abs(d1[:, k] - d0[:, k])) <= 1e-9 * max(np.max(np.abs(d0[:, k])), 1e-300)
        np.testing.assert_array_equal(s1[:, L.S_REGIME], s0[:, L.S_REGIME])


# ---------------------------------------------------------------------------------------------- contact laws
def _step(regime, fa, ta=(0.0, 0.0), v=(0.0, 0.0), phid=(0.0, 0.0), n=2e-6, pp=EXACT, h=2e-4):
    mo, ct = pp.mo, pp.contact
    return L.mo_tangential_step_2d(0.0, 0.0, v[0], v[1], 0.0, 0.0, phid[0], phid[1], regime, fa[0], fa[1],
                                   ta[0], ta[1], n, mo.mass, mo.inertia, mo.radius, ct.static_friction,
                                   ct.dynamic_friction, ct.stribeck_b1_per_newton, ct.stribeck_b3_per_newton,
                                   ct.rolling_k0, ct.rolling_gamma, h)


@pytest.mark.parametrize("pp", [EXACT, replace(EXACT, **{"contact.rolling_k0": 4e-4})], ids=["roll", "slide"])
def test_stick_threshold_is_isotropic(pp):
    n = 2e-6
    thr = min(C.rolling_threshold(n, pp), C.sliding_threshold(n, pp))
    for ang in np.linspace(0.0, 2 * math.pi, 13):
        e = np.array([math.cos(ang), math.sin(ang)])
        below = _step(C.REST, 0.999 * thr * e, n=n, pp=pp)
        assert below[8] == C.REST and below[2] == below[3] == 0.0
        above = _step(C.REST, 1.001 * thr * e, n=n, pp=pp)
        assert above[8] != C.REST
        v = np.array(above[2:4])
        assert np.linalg.norm(v) > 0 and abs(v @ e - np.linalg.norm(v)) <= 1e-12 * np.linalg.norm(v)
        want = C.ROLL if C.rolling_threshold(n, pp) <= C.sliding_threshold(n, pp) else C.SLIDE
        assert above[8] == want


def test_kinetic_friction_opposes_the_slip():
    rng = np.random.default_rng(3)
    pp = replace(EXACT, **{"contact.rolling_k0": 4e-4})
    r = pp.mo.radius
    for _ in range(200):
        v = rng.normal(0, 1e-3, 2)
        phid = rng.normal(0, 1.0, 2)
        fa = rng.normal(0, 3e-7, 2)
        out = _step(C.SLIDE, fa, v=v, phid=phid, pp=pp, h=1e-6)
        vs = v - r * phid
        ffr = np.array(out[9:11])
        assert ffr @ vs < 0
        assert abs(ffr[0] * vs[1] - ffr[1] * vs[0]) <= 1e-9 * np.linalg.norm(ffr) * np.linalg.norm(vs)
        ct = pp.contact
        want = 2e-6 * (ct.dynamic_friction - ct.stribeck_b1_per_newton * np.linalg.norm(vs)
                       + ct.stribeck_b3_per_newton * np.linalg.norm(vs) ** 3)
        assert np.linalg.norm(ffr) == pytest.approx(want, rel=1e-12)


def test_rolling_under_a_transverse_drive_is_stable():
    """The explicit rolling-resistance direction of a 1-D law would make a transverse velocity grow ~20x per
    substep at low speed; the vector law's implicit direction keeps it bounded by the drive."""
    pp = EXACT
    n = 2e-6
    thr = C.rolling_threshold(n, pp)
    v = np.array([1e-4, 1e-9])
    for _ in range(2000):
        out = _step(C.ROLL, (1.3 * thr, 1e-3 * thr), v=v, phid=v / pp.mo.radius, n=n)
        v = np.array(out[2:4])
        assert out[8] == C.ROLL
    assert 0 < v[1] / v[0] < 2e-3  # it tends to the net force's direction, 1e-3 / 1.3


# ---------------------------------------------------------------------------------------------- side walls
def _energy(s, pp, pose):
    mo = pp.mo
    r = mo.radius
    h = np.array(lumen_h_world(s[L.S_X], s[L.S_Y], s[L.S_Z], pose[0], pose[1], pp.magnet_z, pose[2], pose[3],
                               0.5 * pp.magnet.side_x, 0.5 * pp.magnet.side_y, 0.5 * pp.magnet.side_z))
    ke = 0.5 * mo.mass * (s[L.S_X_DOT] ** 2 + s[L.S_Y_DOT] ** 2)
    kr = 0.5 * mo.inertia * (s[L.S_PHI_X_DOT] ** 2 + s[L.S_PHI_Y_DOT] ** 2)
    return ke + kr - 0.5 * pp.force_constant * (h @ h), r


@pytest.mark.parametrize("friction", [0.0, 0.15])
def test_side_wall_holds_the_mo_and_does_no_work(friction):
    """A magnet off to the side pulls the MO across the channel into its wall, then along it: the MO stays
    within the tolerance of the wall, N_side carries the pull, and the energy (kinetic + rolling + the
    induced-moment potential -K|h|^2/2 of the exact force, the magnet held still) never grows."""
    pp = replace(EXACT, **{"fluid.drag_coefficient": 0.0})
    lp = L.LumenPlantParams(plant=pp, side=L.SideWallParams(friction=friction))
    lum = L.straight_lumen(0.2, 0.004, start=(-0.1, 0.0), angle=0.0)
    pose = (0.004, 0.007, 0.3, 0.4)
    s = L.initial_state(lp, 1, xy0=(0.0, 0.0005), magnet0=pose)
    e0, r = _energy(s[0], pp, pose)
    es, pen, nside = [e0], [], []
    for _ in range(45):
        s, d = L.lumen_plant_step(s, pose, lp, lum)
        es.append(_energy(s[0], pp, pose)[0])
        pen.append(abs(s[0, L.S_Y]) + r - lum.half_width)
        nside.append(d[0, L.D_N_SIDE])
    assert max(pen) <= 1e-12 and pen[-1] >= -1e-12  # on the wall, not in it
    assert nside[-1] > 0 and d[0, L.D_SIDE_TIME] > 0
    swing = np.ptp(es)
    assert swing > 0
    assert np.all(np.diff(es) <= 1e-9 * swing), np.max(np.diff(es)) / swing
    if friction == 0.0:
        F = d[0, L.D_F_MY]  # frictionless: the wall carries the whole outward pull of the resting MO
        assert s[0, L.S_REGIME] == C.REST or abs(s[0, L.S_Y_DOT]) == 0.0
        assert d[0, L.D_N_SIDE] == pytest.approx(F, rel=1e-6)


def test_side_wall_friction_opposes_the_motion_along_it():
    pp = replace(EXACT, **{"fluid.drag_coefficient": 0.0})
    out = {}
    for mu in (0.0, 0.3):
        lp = L.LumenPlantParams(plant=pp, side=L.SideWallParams(friction=mu))
        lum = L.straight_lumen(0.2, 0.004, start=(-0.1, 0.0))
        pose = (0.006, 0.006, 0.0, 0.0)
        s = L.initial_state(lp, 1, xy0=(0.0, 0.001), magnet0=pose)
        for _ in range(20):
            s, d = L.lumen_plant_step(s, pose, lp, lum)
        out[mu] = (s[0, L.S_X], d[0, L.D_F_SIDE_FR], s[0, L.S_X_DOT])
    assert out[0.0][1] == 0.0
    assert out[0.3][0] < out[0.0][0]  # friction along the wall slows the MO's run toward the magnet
    assert out[0.3][1] * out[0.3][2] <= 0.0


# ---------------------------------------------------------------------------------------------- drives
def test_y_axis_is_the_x_axis_and_psi_reaches_its_steady_state():
    lp = L.LumenPlantParams(plant=EXACT)
    lum = L.straight_lumen(0.2, 0.004, start=(-0.1, 0.0))
    s = L.initial_state(lp, 1)
    for _ in range(15):
        s, _ = L.lumen_plant_step(s, [0.02, 0.02, 30.0, 0.0], lp, lum)
    np.testing.assert_array_equal(s[:, [L.S_X_M, L.S_X_M_DOT, L.S_I_X]], s[:, [L.S_Y_M, L.S_Y_M_DOT, L.S_I_Y]])
    d = lp.drive
    w = motor_steady_speed(EXACT.drive.voltage_limit, d.resistance_psi, d.backemf_psi, d.torque_constant_psi,
                           d.efficiency_psi, d.viscous_psi)
    assert s[0, L.S_PSI_DOT] == pytest.approx(w / d.gear_ratio_psi, rel=1e-6)  # saturated: the motor's speed
    for _ in range(30):
        s, _ = L.lumen_plant_step(s, [0.02, -0.015, 1.0, 0.0], lp, lum)
    assert s[0, L.S_Y_M] == pytest.approx(-0.015, abs=1e-7) and s[0, L.S_PSI] == pytest.approx(1.0, abs=1e-6)
    assert abs(s[0, L.S_PSI_DOT]) < 1e-4


def test_y_end_stops():
    lp = L.LumenPlantParams(plant=EXACT, drive=L.LumenDriveParams(y_min=-0.01, y_max=0.02))
    lum = L.straight_lumen(0.2, 0.004, start=(-0.1, 0.0))
    s = L.initial_state(lp, 1)
    for _ in range(30):
        s, _ = L.lumen_plant_step(s, [0.0, 0.05, 0.0, 0.0], lp, lum)
    assert s[0, L.S_Y_M] == 0.02 and s[0, L.S_Y_M_DOT] <= 0.0


@pytest.mark.slow
def test_converges_as_the_substep_shrinks():
    """The scene of the rotation test at 2e-4, 1e-4, 5e-5 s: the differences fall (first order)."""
    ends = []
    for hmax in (4e-4, 2e-4, 1e-4, 5e-5):
        pp = replace(EXACT, **{"numerics.max_substep": hmax})
        lp = L.LumenPlantParams(plant=pp)
        lum = _arc_lumen(0.03, 1.2, 0.004, center=(0.0, 0.03))
        s = L.initial_state(lp, 1)
        for k in range(30):
            t = k / 30
            s, _ = L.lumen_plant_step(s, [0.012 * math.sin(2.0 * t), 0.006 * math.sin(3.1 * t),
                                          0.4 * math.sin(1.3 * t), 0.5 * math.sin(1.7 * t)], lp, lum)
        ends.append(s[0, [L.S_X, L.S_Y]])
    diffs = [np.linalg.norm(ends[k] - ends[-1]) for k in range(3)]
    assert diffs[0] > diffs[1] > diffs[2]
    assert diffs[2] < 0.01 * np.linalg.norm(ends[-1])


# ---------------------------------------------------------------------------------------------- batch, input
def test_batch_equals_single_plants_serial_and_threaded():
    rng = np.random.default_rng(5)
    n = L.PARALLEL_THRESHOLD + 3
    lp = L.LumenPlantParams(plant=EXACT)
    lums = [L.straight_lumen(0.2, 0.004, start=(-0.1, y), angle=a)
            for y, a in zip(rng.uniform(-0.003, 0.003, n), rng.uniform(-0.2, 0.2, n))]
    lums[1] = _arc_lumen(0.03, 1.2, 0.005, center=(0.0, 0.03))
    s = L.initial_state(lp, n)
    s[:, L.S_Y] = [lu.points[100, 1] if lu.n_points > 100 else 0.0 for lu in lums]
    s[:, L.S_X] = [lu.points[100, 0] if lu.n_points > 100 else 0.0 for lu in lums]
    cmd = np.column_stack([rng.uniform(-0.01, 0.01, n), rng.uniform(-0.01, 0.01, n), rng.uniform(-1, 1, n),
                           rng.uniform(-0.8, 0.8, n)])
    batch = s
    for _ in range(4):
        batch, db = L.lumen_plant_step(batch, cmd, lp, lums)
    for i in (0, 1, n - 1):
        one = s[i:i + 1]
        for _ in range(4):
            one, do = L.lumen_plant_step(one, cmd[i], lp, lums[i])
        np.testing.assert_array_equal(one[0], batch[i])
        np.testing.assert_array_equal(do[0], db[i])


def test_bad_input_is_refused():
    lp = L.LumenPlantParams(plant=EXACT)
    lum = L.straight_lumen(0.2, 0.004)
    s = L.initial_state(lp, 1)
    with pytest.raises(UserInputError, match="command"):
        L.lumen_plant_step(s, [0.0, 0.0, 0.0], lp, lum)
    with pytest.raises(UserInputError, match="command"):
        L.lumen_plant_step(s, [0.0, np.nan, 0.0, 0.0], lp, lum)
    with pytest.raises(UserInputError, match="half-width"):
        L.lumen_plant_step(s, [0.0] * 4, lp, L.straight_lumen(0.2, 0.0015))
    with pytest.raises(UserInputError, match="lumens for"):
        L.lumen_plant_step(L.initial_state(lp, 3), [0.0] * 4, lp, [lum, lum])
    with pytest.raises(UserInputError, match="state must"):
        L.lumen_plant_step(s[:, :5], [0.0] * 4, lp, lum)
    with pytest.raises(UserInputError, match="unit vectors"):
        L.Lumen(lum.points, 2 * lum.tangents, lum.ds, lum.half_width)
    with pytest.raises(UserInputError, match="arc-length step"):
        L.Lumen(lum.points[::2], lum.tangents[::2], lum.ds, lum.half_width)
    with pytest.raises(ParameterError, match="y_min"):
        L.LumenDriveParams(y_min=0.01, y_max=0.0)
    with pytest.raises(ParameterError, match="kp_psi"):
        L.LumenDriveParams(kp_psi=-1.0)
    with pytest.raises(ParameterError, match="friction"):
        L.SideWallParams(friction=-0.1)
    with pytest.raises(ParameterError, match="tolerance"):
        L.SideWallParams(tolerance=1e-3)


def test_layout_constants_match_their_names():
    for fields, prefix in ((L.STATE_FIELDS, "S_"), (L.DIAG_FIELDS, "D_"), (L.LPARAM_FIELDS, "L_")):
        for k, name in enumerate(fields):
            assert getattr(L, prefix + name.upper()) == k, name


@pytest.mark.slow
@pytest.mark.stress("lumen_plant")
def test_lumen_plant_stays_in_bounds_under_numba_boundscheck(stress_result):
    res = stress_result
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    assert "total" in res.stdout
