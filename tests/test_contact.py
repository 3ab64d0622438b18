"""Wall contact, friction, rolling resistance and regimes (docs/model.md §1.6-1.8, §1.11; acceptance tests §6.4,
§6.5).

Conventions (docs/model.md §1.2): F_fr is the tangential wall force on the MO (+x), rolling without slip means
v_s = x' - r phi' = 0, N = W - F_mz on the wall (constraint contact), rolling resistance k_r N with
k_r = k_r0 + gamma N, static friction limit k_frS N.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from magnav_gym.params import profile, replace
from magnav_gym.physics import plant as pl
from magnav_gym.physics.contact import (REST, ROLL, ROLL_SLIP, SLIDE,
                                        kinetic_friction, mo_tangential_step, normal_constraint,
                                        rolling_threshold, sliding_threshold)
from magnav_gym.physics.forces import magnetic_force

P = profile("P")
H = P.substep


def _run(params, x0, x_m0, command, frames, theta0=0.0):
    """Run `frames` plant steps; `command(k)` -> (x_m_ref, theta_ref). Returns (states, diags) arrays."""
    s = pl.initial_state(params, 1, x0=x0, x_m0=x_m0, theta0=theta0)
    states, diags = [], []
    for k in range(frames):
        s, d = pl.plant_step(s, np.asarray(command(k), float), params)
        states.append(s[0].copy())
        diags.append(d[0].copy())
    return np.array(states), np.array(diags)


def _contact_args(params):
    c, mo = params.contact, params.mo
    return dict(m=mo.mass, inertia=mo.inertia, r=mo.radius, k_s=c.static_friction, k_d=c.dynamic_friction,
                b1n=c.stribeck_b1_per_newton, b3n=c.stribeck_b3_per_newton, k_r0=c.rolling_k0,
                gamma=c.rolling_gamma)


def _step(params, x, xd, phi, phid, regime, f_a, t_a, n, h=H):
    a = _contact_args(params)
    return mo_tangential_step(x, xd, phi, phid, regime, f_a, t_a, n, a["m"], a["inertia"], a["r"], a["k_s"],
                              a["k_d"], a["b1n"], a["b3n"], a["k_r0"], a["gamma"], h)


def _static_forces(dx, params=P):
    """(F_mx, N) of the MO at rest at offset dx on the wall, theta = 0."""
    F = magnetic_force(np.array([dx, -params.magnet.y_offset, params.magnet.depth]), 0.0, params)
    return F[0], normal_constraint(F[2], params.weight, 0.0)


# ------------------------------------------------------------------------------------------ §6.4 statics
def test_statics_thresholds_at_minus_2mm_and_minus_9mm():
    """docs/model.md §6.4: at dx = -2 mm, F_x = 1.77e-7 N, N = 2.22 uN, rolling threshold k_r N / r = 4.95e-7 N,
    sliding threshold k_frS N = 5.5e-7 N; at dx = -9 mm F_x = 5.86e-7 N, N = 1.43 uN, rolling threshold
    2.62e-7 N. Checked within 1 %."""
    fx, n = _static_forces(-2e-3)
    assert fx == pytest.approx(1.77e-7, rel=0.01)
    assert n == pytest.approx(2.22e-6, rel=0.01)
    assert rolling_threshold(n, P) == pytest.approx(4.95e-7, rel=0.01)
    assert sliding_threshold(n, P) == pytest.approx(5.5e-7, rel=0.01)
    assert rolling_threshold(n, P) == pytest.approx((P.contact.rolling_k0 + P.contact.rolling_gamma * n) * n
                                                    / P.mo.radius, rel=1e-14)
    fx, n = _static_forces(-9e-3)
    assert fx == pytest.approx(5.86e-7, rel=0.01)
    assert n == pytest.approx(1.43e-6, rel=0.01)
    assert rolling_threshold(n, P) == pytest.approx(2.62e-7, rel=0.01)


def test_statics_rest_at_minus_2mm():
    """Magnet parked at dx = x - x_m = -2 mm (MO at 0, magnet at +2 mm, command = magnet position, theta = 0):
    F_x = 1.77e-7 N < min(k_r N / r, k_frS N) = 4.95e-7 N, so the MO stays in REST for 0.5 s, x exactly 0.
    The diagnostics (table force model, constraint contact) must show the same thresholds."""
    frames = int(round(0.5 * P.sensor.camera_rate))
    st, dg = _run(P, 0.0, 2e-3, lambda k: (2e-3, 0.0), frames)
    assert np.all(st[:, pl.S_X] == 0.0)
    assert np.all(st[:, pl.S_X_DOT] == 0.0) and np.all(st[:, pl.S_PHI_DOT] == 0.0)
    assert np.all(st[:, pl.S_REGIME] == REST) and np.all(dg[:, pl.D_REGIME] == REST)
    assert np.all(np.abs(st[:, pl.S_X_M] - 2e-3) < 1e-12)
    np.testing.assert_allclose(dg[:, pl.D_REST_TIME], P.control_period, rtol=1e-9)
    assert dg[0, pl.D_F_MX] == pytest.approx(1.77e-7, rel=0.01)
    assert dg[0, pl.D_N] == pytest.approx(2.22e-6, rel=0.01)
    # at rest the wall holds the MO: F_fr = -F_a
    assert dg[-1, pl.D_F_FR] == pytest.approx(-dg[-1, pl.D_F_MX], rel=1e-12)


def test_statics_rolls_at_minus_9mm():
    """Magnet parked at dx = -9 mm: F_x = 5.86e-7 N exceeds k_r N / r = 2.62e-7 N (and k_frS N = 3.58e-7 N);
    since k_r / r < k_frS the MO breaks away by rolling, and pure rolling needs only |F_fr| = F_x - m x'' =
    3.55e-7 N < k_frS N, so it rolls toward the magnet (+x) and comes to rest again short of it (the pull
    falls below the rolling resistance near dx = -1.5 mm)."""
    frames = int(round(0.5 * P.sensor.camera_rate))
    st, dg = _run(P, 0.0, 9e-3, lambda k: (9e-3, 0.0), frames)
    x = st[:, pl.S_X]
    assert x[0] > 1e-3
    assert np.all(np.diff(x) >= 0.0)  # only toward the magnet
    assert dg[0, pl.D_REGIME] == ROLL
    assert np.any(st[:, pl.S_REGIME] == ROLL)
    assert 0.0 < 9e-3 - x[-1] < 9e-3  # stopped before passing the magnet
    assert st[-1, pl.S_REGIME] == REST


# --------------------------------------------------------------------------------------- §6.5 bookkeeping
def test_regime_bookkeeping_in_plant():
    """Magnet command sweeping x_m_ref = 18 mm sin(2 pi 0.25 t) (the MC preset) for 4 s, MO starting under
    the magnet. At every frame end reported as 'roll' (2): x' - r phi' = 0 to 1e-12 relative; in frames
    reported REST/ROLL: |F_fr| <= k_frS N. Both REST and ROLL must occur (stick-roll, docs/model.md §1.8)."""
    w = 2 * math.pi * 0.25
    T = P.control_period
    st, dg = _run(P, 0.0, 0.0, lambda k: (0.018 * math.sin(w * (k + 1) * T), 0.0), int(4.0 / T))
    r = P.mo.radius
    roll = dg[:, pl.D_REGIME] == ROLL
    rest = dg[:, pl.D_REGIME] == REST
    assert roll.sum() > 10 and rest.sum() > 0
    xd, phid = st[:, pl.S_X_DOT], st[:, pl.S_PHI_DOT]
    vs = np.abs(xd - r * phid)
    assert np.all(vs[roll] <= 1e-12 * np.abs(xd[roll]))
    assert np.all(st[roll, pl.S_REGIME] == ROLL)
    assert np.all(xd[rest] == 0.0) and np.all(phid[rest] == 0.0)
    stick = roll | rest
    assert np.all(np.abs(dg[stick, pl.D_F_FR]) <= P.contact.static_friction * dg[stick, pl.D_N] * (1 + 1e-12))
    # the MO follows the magnet (it is dragged, not lost)
    assert np.abs(st[:, pl.S_X] - st[:, pl.S_X_M]).max() < 0.012


@pytest.mark.parametrize("k_r0", [1.1e-4, 2.0e-4, 4.0e-4])
def test_stick_friction_bound_random(k_r0):
    """mo_tangential_step on 5000 random consistent inputs (REST, or ROLL with x' = r phi'; |F_a| <= 3 uN,
    N in [0.3, 3] uN, small viscous torque): whenever the result is REST or ROLL, |F_fr| <= k_frS N, and
    ROLL has x' - r phi' = 0 (docs/model.md §6.5). k_r0 = 4e-4 m > k_frS r makes the slip branch reachable."""
    p = replace(P, **{"contact.rolling_k0": k_r0})
    a = _contact_args(p)
    args = (a["m"], a["inertia"], a["r"], a["k_s"], a["k_d"], a["b1n"], a["b3n"], a["k_r0"], a["gamma"])
    rng = np.random.default_rng(int(k_r0 * 1e6))
    r = p.mo.radius
    k_s = p.contact.static_friction
    size = 5000
    ns = rng.uniform(0.3e-6, 3e-6, size)
    f_as = rng.uniform(-3e-6, 3e-6, size)
    rolling = rng.random(size) >= 0.4
    xds = np.where(rolling, rng.choice([-1.0, 1.0], size) * 10 ** rng.uniform(-6, -1, size), 0.0)
    hs = rng.choice([2e-5, 2e-4], size)
    count = {REST: 0, ROLL: 0, SLIDE: 0, ROLL_SLIP: 0}
    for n, f_a, roll, xd, h in zip(ns.tolist(), f_as.tolist(), rolling.tolist(), xds.tolist(), hs.tolist()):
        regime = ROLL if roll else REST
        phid = xd / r
        t_a = -(4.0 / 3.0) * 1e-8 * r * r * phid
        x, xd1, phi, phid1, reg, f_fr = mo_tangential_step(0.0, xd, 0.0, phid, regime, f_a, t_a, n, *args, h)
        count[reg] += 1
        if reg in (REST, ROLL):
            assert abs(f_fr) <= k_s * n * (1 + 1e-12), (regime, f_a, n, xd, f_fr)
        if reg == ROLL:
            assert abs(xd1 - r * phid1) <= 1e-12 * abs(xd1)
            assert xd1 != 0.0
        if reg == REST:
            assert xd1 == 0.0 and phid1 == 0.0
    assert count[ROLL] > 300 and count[REST] > 300
    if k_r0 > k_s * r:
        assert count[SLIDE] + count[ROLL_SLIP] > 300


@pytest.mark.parametrize("k_r0", [1.1e-4, 4.0e-4], ids=["roll-first", "slide-first"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_stick_threshold(k_r0, sign):
    """A resting MO (T_a = 0) holds iff |F_a| <= min(k_frS N, k_r N / r) (docs/model.md §1.8): 1e-9 below the
    threshold it stays REST with F_fr = -F_a; 1e-9 above it leaves REST, by ROLL if k_r/r <= k_frS
    (Profile P), else by SLIP (sliding without rolling)."""
    p = replace(P, **{"contact.rolling_k0": k_r0})
    for n in (0.5e-6, 1.43e-6, 2.22e-6, 3e-6):
        thr = min(sliding_threshold(n, p), rolling_threshold(n, p))
        below = _step(p, 0.0, 0.0, 0.0, 0.0, REST, sign * thr * (1 - 1e-9), 0.0, n)
        assert below[4] == REST and below[1] == 0.0 and below[0] == 0.0
        assert below[5] == pytest.approx(-sign * thr * (1 - 1e-9), rel=1e-14)
        above = _step(p, 0.0, 0.0, 0.0, 0.0, REST, sign * thr * (1 + 1e-9), 0.0, n)
        expect = ROLL if rolling_threshold(n, p) <= sliding_threshold(n, p) else SLIDE
        assert above[4] == expect
        assert above[1] * sign > 0.0  # moves along the force


def test_slip_regime_sliding_without_rolling():
    """With k_r0 = 4e-4 m (k_r / r = 0.4 > k_frS = 0.25) a force F_a = 8e-7 N > k_frS N (N = 2 uN) makes the
    MO slide without rolling (paper regime 2): phi' = 0 because r F_kin = r k_frD N < k_r N. The kinetic
    friction follows F_fr = -sgn(v_s) N (k_frD - b1n v + b3n v^3), and m x'' = F_a + F_fr (semi-implicit
    Euler)."""
    p = replace(P, **{"contact.rolling_k0": 4e-4, "contact.rolling_gamma": 0.0})
    c, m = p.contact, p.mo.mass
    n, f_a, h = 2e-6, 8e-7, 2e-5
    x, xd, phi, phid, reg = 0.0, 0.0, 0.0, 0.0, REST
    xd_ref = 0.0
    for k in range(200):
        x, xd, phi, phid, reg, f_fr = _step(p, x, xd, phi, phid, reg, f_a, 0.0, n, h)
        assert reg == SLIDE and phid == 0.0 and phi == 0.0
        fk = kinetic_friction(abs(xd_ref), n, c.dynamic_friction, c.stribeck_b1_per_newton,
                              c.stribeck_b3_per_newton)
        assert f_fr == pytest.approx(-fk, rel=1e-12)
        xd_ref = xd_ref + h * (f_a - fk) / m
        assert xd == pytest.approx(xd_ref, rel=1e-10)
    assert x > 0.0 and xd > 0.0
    # F0 = k_frD N at zero slip speed, and the Stribeck dip: F_kin(v*) = (1 - delta_S) F0
    f0 = kinetic_friction(0.0, n, c.dynamic_friction, c.stribeck_b1_per_newton, c.stribeck_b3_per_newton)
    assert f0 == pytest.approx(0.15 * n, rel=1e-14)
    fmin = kinetic_friction(c.stribeck_speed, n, c.dynamic_friction, c.stribeck_b1_per_newton,
                            c.stribeck_b3_per_newton)
    assert fmin == pytest.approx(0.8 * f0, rel=1e-12)


def test_slip_locks_into_rolling():
    """A sliding MO with kinetic friction decelerating the contact point locks into ROLL when v_s would change
    sign, with the angular momentum about the contact point conserved: x'+ = (m x' + J phi'/r)/(m + J/r^2)."""
    p = replace(P, **{"contact.rolling_k0": 0.0, "contact.rolling_gamma": 0.0})
    m, J, r = p.mo.mass, p.mo.inertia, p.mo.radius
    n, h = 2e-6, 2e-5
    x, xd, phi, phid, reg = 0.0, 0.01, 0.0, 0.0, SLIDE  # thrown forward without spin
    for k in range(100000):
        x, xd, phi, phid, reg, f_fr = _step(p, x, xd, phi, phid, reg, 0.0, 0.0, n, h)
        if reg not in (SLIDE, ROLL_SLIP):
            break
    assert reg == ROLL
    assert abs(xd - r * phid) <= 1e-12 * abs(xd)
    # angular momentum about the contact point L = m x' r + J phi' is conserved by the contact force
    # (its moment about the contact point is zero): L = m * 0.01 * r initially
    assert m * xd * r + J * phid == pytest.approx(m * 0.01 * r, rel=2e-3)
    assert xd == pytest.approx(0.01 / 1.4, rel=2e-3)  # m x' / (m + J/r^2) with J = 0.4 m r^2


def test_rolling_dynamics():
    """Pure rolling: (m + J/r^2) x'' = F_a - sgn(x') k_r N / r; required friction F_fr = m x'' - F_a."""
    p = P
    m, J, r = p.mo.mass, p.mo.inertia, p.mo.radius
    n, f_a, h = 1.5e-6, 4e-7, 2e-4
    kr = p.contact.rolling_k0 + p.contact.rolling_gamma * n
    x, xd, phi, phid, reg, f_fr = _step(p, 0.0, 0.01, 0.0, 0.01 / r, ROLL, f_a, 0.0, n, h)
    xdd = (f_a - kr * n / r) / (m + J / r**2)
    assert reg == ROLL
    assert xd == pytest.approx(0.01 + h * xdd, rel=1e-12)
    assert f_fr == pytest.approx(m * xdd - f_a, rel=1e-12)
    assert x == pytest.approx(h * xd, rel=1e-14) and phi == pytest.approx(h * xd / r, rel=1e-14)
    # decelerating through zero speed within one step -> REST
    out = _step(p, 0.0, 1e-6, 0.0, 1e-3, ROLL, -f_a, 0.0, n, h)
    assert out[4] == REST and out[1] == 0.0


# --------------------------------------------------------------------------------------- Kelvin-Voigt
def test_kelvin_voigt_converges_to_constraint():
    """The same 1 s open-loop run (magnet ramp x_m_ref = 5 mm + 10 mm/s t plus a 3 mm, 2 Hz wobble, from the
    MO at 0) with contact.model = 'kelvin_voigt' (k_c = 28 N/m, implicit) and 'constraint': x agrees to 1 % of
    the travelled distance and N to 1 % (the KV penetration N/k_c ~ 7e-8 m hardly changes the force).
    Measured: 1.4e-7 (x) and 1.5e-7 (N)."""
    T = P.control_period
    frames = int(round(1.0 / T))

    def cmd(k):
        t = k * T
        return (0.005 + 0.01 * t + 0.003 * math.sin(2 * math.pi * 2.0 * t), 0.0)

    st_c, dg_c = _run(P, 0.0, 0.005, cmd, frames)
    pk = replace(P, **{"contact.model": "kelvin_voigt"})
    st_k, dg_k = _run(pk, 0.0, 0.005, cmd, frames)
    travelled = np.ptp(st_c[:, pl.S_X])
    assert travelled > 5e-3
    assert np.abs(st_k[:, pl.S_X] - st_c[:, pl.S_X]).max() < 0.01 * travelled
    assert np.abs(dg_k[:, pl.D_N] - dg_c[:, pl.D_N]).max() < 0.01 * dg_c[:, pl.D_N].max()
    # the KV MO really sits in the wall by ~N/k_c
    pen = P.mo.radius - st_k[:, pl.S_Z]
    np.testing.assert_allclose(pen, dg_k[:, pl.D_N] / pk.contact.stiffness, rtol=0.05)


def test_roll_to_slip_direction():
    """A rolling MO (x' = r phi' > 0) hit by F_a = 3 uN at N = 1 uN needs |F_fr| = 0.97 uN > k_frS N to keep
    rolling, so it must SLIP forward (contact point faster than r phi'): regime SLIP, F_fr = -F_kin < 0
    (friction opposes the forward slip), x' > r phi' after the step. Checked for 200 speeds 1-50 mm/s."""
    r = P.mo.radius
    n, f_a = 1e-6, 3e-6
    c = P.contact
    wrong = []
    for xd in np.linspace(0.001, 0.05, 200):
        _, xd1, _, phid1, reg, f_fr = _step(P, 0.0, xd, 0.0, xd / r, ROLL, f_a, 0.0, n)
        fk = kinetic_friction(0.0, n, c.dynamic_friction, c.stribeck_b1_per_newton, c.stribeck_b3_per_newton)
        if not (reg == ROLL_SLIP and f_fr == pytest.approx(-fk, rel=1e-6) and xd1 > r * phid1):
            wrong.append((xd, reg, f_fr))
    assert not wrong, f"{len(wrong)}/200 wrong, e.g. {wrong[:3]}"


def test_electrostatic_switch_adds_image_force_to_normal_load():
    """Eq. 7 option: F_el = q^2 / (16 pi eps0 eps delta^2) toward the wall adds to N in contact
    (delta = delta_min there). q_e = 0 (default) leaves the plant unchanged."""
    import math

    from magnav_gym.params import replace as prepl

    base = P
    q = 2e-12  # C: F_el = 2e-12^2 / (16 pi 8.854e-12 80 (5e-6)^2) ~ 4.5e-9 N at the 5 um roughness gap
    charged = prepl(base, **{"mo.charge": q})
    f_el = q**2 / (16 * math.pi * 8.8541878128e-12 * 80.0 * base.fluid.min_gap**2)
    assert charged.electrostatic_constant / base.fluid.min_gap**2 == pytest.approx(f_el)
    s = pl.initial_state(base)
    _, d0 = pl.plant_step(s, [0.0, 0.0], base)
    _, d1 = pl.plant_step(s, [0.0, 0.0], charged)
    assert d1[0, pl.D_N] - d0[0, pl.D_N] == pytest.approx(f_el, rel=1e-9)
