"""Magnet drives: DC motors with inductance under P(D) position control, and the first-order lag
(docs/model.md §1.12, C18).

DC motor per axis (motor-side speed w, output q = ratio * motor angle):
    L i' = u - R i - k_e w,   J w' = eta k_m i - b w   =>  steady state w = eta k_m u / (R b + eta k_m k_e),
    i = (u - k_e w) / R.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from magnav_gym.params import profile, replace
from magnav_gym.physics import plant as pl
from magnav_gym.physics.drive import dc_motor_step, lag_step, motor_steady_speed, position_controller

P = profile("P")
DR = P.drive


def _x_axis():
    return dict(inductance=DR.inductance_x, resistance=DR.resistance_x, k_e=DR.backemf_x,
                k_m=DR.torque_constant_x, eta=DR.efficiency_x, inertia=DR.inertia_x, b=DR.viscous_x,
                ratio=DR.transmission)


def _theta_axis():
    return dict(inductance=DR.inductance_theta, resistance=DR.resistance_theta, k_e=DR.backemf_theta,
                k_m=DR.torque_constant_theta, eta=DR.efficiency_theta, inertia=DR.inertia_theta,
                b=DR.viscous_theta, ratio=1.0 / DR.gear_ratio_theta)


def _second_order(ax):
    """(v_inf / u, omega_n, zeta) of the linear motor: w/u = eta k_m / ((L s + R)(J s + b) + eta k_m k_e)."""
    keys = ("inductance", "resistance", "k_e", "k_m", "eta", "inertia", "b")
    L, R, ke, km, eta, J, b = (ax[k] for k in keys)
    wn = math.sqrt((R * b + eta * km * ke) / (L * J))
    zeta = (R / L + b / J) / (2 * wn)
    return eta * km / (R * b + eta * km * ke), wn, zeta


def _v_max():
    return motor_steady_speed(DR.voltage_limit, DR.resistance_x, DR.backemf_x, DR.torque_constant_x,
                              DR.efficiency_x, DR.viscous_x) * DR.transmission


@pytest.mark.parametrize("axis", [_x_axis, _theta_axis], ids=["x", "theta"])
@pytest.mark.parametrize("u", [24.0, -7.5, 3.0])
def test_motor_steady_state(axis, u):
    """Constant u for 1 s (>> 1/(zeta omega_n) ~ 12 ms) with h = 1e-4 s: the speed equals motor_steady_speed
    to 1e-6 relative and the current equals (u - k_e w)/R (the implicit update has the exact steady state)."""
    ax = axis()
    q, qd, i = 0.0, 0.0, 0.0
    h = 1e-4
    for _ in range(10000):
        q, qd, i = dc_motor_step(q, qd, i, u, h, ax["inductance"], ax["resistance"], ax["k_e"], ax["k_m"],
                                 ax["eta"], ax["inertia"], ax["b"], ax["ratio"])
    w = qd / ax["ratio"]
    w_ss = motor_steady_speed(u, ax["resistance"], ax["k_e"], ax["k_m"], ax["eta"], ax["b"])
    assert w == pytest.approx(w_ss, rel=1e-6)
    assert w_ss == pytest.approx(_second_order(ax)[0] * u, rel=1e-14)
    assert i == pytest.approx((u - ax["k_e"] * w) / ax["resistance"], rel=1e-6)
    # torque balance b w = eta k_m i
    assert ax["b"] * w == pytest.approx(ax["eta"] * ax["k_m"] * i, rel=1e-6)


def test_voltage_limited_speed_value():
    """24 V through rho_x = 1 mm/rad gives v_max = 0.120 m/s (docs/model.md §1.12); 8 rad/s on the tilt axis."""
    assert _v_max() == pytest.approx(0.12, rel=1e-3)
    w = motor_steady_speed(DR.voltage_limit, DR.resistance_theta, DR.backemf_theta, DR.torque_constant_theta,
                           DR.efficiency_theta, DR.viscous_theta) / DR.gear_ratio_theta
    assert w == pytest.approx(8.0, rel=0.01)


def test_position_controller_saturates():
    """u = sat(K_p (q_ref - q) - K_d q', +-U_max)."""
    assert position_controller(0.001, 0.0, 0.0, 1e4, 0.0, 24.0) == pytest.approx(10.0)
    assert position_controller(0.1, 0.0, 0.0, 1e4, 0.0, 24.0) == 24.0
    assert position_controller(-0.1, 0.0, 0.0, 1e4, 0.0, 24.0) == -24.0
    assert position_controller(0.0, 0.0, 2.0, 1e4, 3.0, 24.0) == pytest.approx(-6.0)


def test_closed_loop_position_step():
    """Closed-loop 5 mm step through plant_step (DC drive, K_p = 1e4 V/m): x_m within 1 % of 5 mm by 0.2 s
    and no overshoot beyond 1 %.

    Speed: the motor is lightly damped (zeta = 0.21, omega_n = 430 rad/s, docs/model.md §1.12), so under the
    saturated 24 V the speed overshoots the voltage-limited v_max = 0.12 m/s to v_max (1 + exp(-pi zeta /
    sqrt(1 - zeta^2))) = 0.182 m/s at ~7 ms (the brief's 'never exceeds 0.12 m/s' is not a property of this
    model). Checked instead: the substep speed peak equals that second-order prediction within 2 % (and occurs
    at pi / omega_d), and |x_m'| <= v_max at every frame end (after the 7 ms transient)."""
    T = P.control_period
    s = pl.initial_state(P, 1, x0=-0.03, x_m0=0.0)
    xs, vs = [], []
    for k in range(int(round(0.3 / T))):
        s, _ = pl.plant_step(s, np.array([0.005, 0.0]), P)
        xs.append(s[0, pl.S_X_M])
        vs.append(s[0, pl.S_X_M_DOT])
    xs, vs = np.array(xs), np.array(vs)
    t = (np.arange(len(xs)) + 1) * T
    settled = t >= 0.2 - 1e-12
    assert np.all(np.abs(xs[settled] - 0.005) < 0.01 * 0.005)
    assert xs.max() < 0.005 * 1.01
    v_max = _v_max()
    assert np.all(np.abs(vs) <= v_max * (1 + 1e-9))

    # the same loop substep by substep (plant_step uses exactly these kernels)
    ax = _x_axis()
    h = P.substep
    q, qd, i = 0.0, 0.0, 0.0
    qq, vv = [], []
    for _ in range(int(0.05 / h)):
        u = position_controller(0.005, q, qd, DR.kp_x, DR.kd_x, DR.voltage_limit)
        q, qd, i = dc_motor_step(q, qd, i, u, h, ax["inductance"], ax["resistance"], ax["k_e"], ax["k_m"],
                                 ax["eta"], ax["inertia"], ax["b"], ax["ratio"])
        qq.append(q)
        vv.append(qd)
    qq, vv = np.array(qq), np.array(vv)
    tt = (np.arange(len(qq)) + 1) * h
    _, wn, zeta = _second_order(ax)
    v_peak = v_max * (1 + math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)))
    assert 0.15 < v_peak < 0.2
    assert vv.max() == pytest.approx(v_peak, rel=0.02)
    assert tt[vv.argmax()] == pytest.approx(math.pi / (wn * math.sqrt(1 - zeta**2)), rel=0.05)


def test_lag_step_time_constant():
    """Exact first-order lag: after tau a unit step reaches 1 - 1/e (any substep split); tau = 28 ms
    for couple_c = 0.3 per 10 ms (docs/model.md C18)."""
    tau = DR.lag_time_constant
    assert tau == pytest.approx(-0.01 / math.log(0.7), rel=1e-14)
    assert tau == pytest.approx(0.028, abs=0.0005)
    for n in (1, 7, 100):
        q = 0.0
        for _ in range(n):
            q, qd, i = lag_step(q, 1.0, tau / n, tau)
        assert q == pytest.approx(1.0 - math.exp(-1.0), rel=1e-12)
        assert i == 0.0


def test_lag_drive_in_plant():
    """drive.model = 'lag' in plant_step: x_m(t) = x_ref (1 - exp(-t/tau)) at every frame end (to 1e-9)."""
    p = replace(P, **{"drive.model": "lag"})
    tau = p.drive.lag_time_constant
    T = p.control_period
    s = pl.initial_state(p, 1, x0=-0.03, x_m0=0.0)
    for k in range(1, 8):
        s, _ = pl.plant_step(s, np.array([0.004, 0.2]), p)
        assert s[0, pl.S_X_M] == pytest.approx(0.004 * (1 - math.exp(-k * T / tau)), rel=1e-9)
        assert s[0, pl.S_THETA_M] == pytest.approx(0.2 * (1 - math.exp(-k * T / tau)), rel=1e-9)
    # after tau exactly 1 - 1/e is reached (one 'frame' of length tau)
    p2 = replace(p, **{"sensor.camera_rate": 1.0 / tau})
    s, _ = pl.plant_step(pl.initial_state(p2, 1, x0=-0.03), np.array([0.004, 0.0]), p2)
    assert s[0, pl.S_X_M] == pytest.approx(0.004 * (1 - math.exp(-1.0)), rel=1e-9)


@pytest.mark.parametrize("model", ["dc", "lag"])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_end_stops(model, side):
    """Commanding x_m beyond the travel (+-0.1 m vs +-0.06 m) parks the carriage at the end stop and never
    beyond it."""
    p = replace(P, **{"drive.model": model})
    lim = p.drive.x_max if side > 0 else p.drive.x_min
    s = pl.initial_state(p, 1, x0=0.0, x_m0=side * 0.05)
    xs = []
    for _ in range(int(round(0.4 / p.control_period))):
        s, _ = pl.plant_step(s, np.array([side * 0.1, 0.0]), p)
        xs.append(s[0, pl.S_X_M])
        assert side * s[0, pl.S_X_M_DOT] <= 0.0 or side * s[0, pl.S_X_M] < side * lim
    xs = np.array(xs)
    assert np.all(side * xs <= side * lim)
    assert xs[-1] == lim


@pytest.mark.parametrize("overrides", [{}, {"drive.model": "lag"}, {"contact.model": "kelvin_voigt"}])
def test_no_subnormal_state_after_settling(overrides):
    """Values decaying toward zero (drive currents and speeds, a carriage settling on x_m = 0, z' on the
    wall) are flushed before they turn subnormal (several times slower arithmetic): after a move and 60 s
    at rest on a zero setpoint every state entry is 0 or a normal float."""
    p = replace(P, **overrides)
    s = pl.initial_state(p, 1, x0=0.0, x_m0=0.01, theta0=0.3)
    for _ in range(round(60.0 / p.control_period)):
        s, _ = pl.plant_step(s, np.array([0.0, 0.0]), p)
        tiny = (s != 0.0) & (np.abs(s) < np.finfo(float).tiny)
        assert not tiny.any(), [pl.STATE_FIELDS[j] for j in np.flatnonzero(tiny[0])]


def test_processing_delay_holds_the_last_command_and_shifts_the_drive_response():
    """A command issued at a frame start takes effect sensor.processing_delay later. From rest, a delayed frame
    of n substeps is the undelayed response over n - k substeps (the drives hold still for the first k)."""
    import numpy as np

    from magnav_gym.params import profile, replace
    from magnav_gym.physics import plant as pl

    base = profile("P")
    h, n, k = base.substep, base.substeps, 25
    delayed = replace(base, **{"sensor.processing_delay": k * h})
    shorter = replace(base, **{"sensor.camera_rate": 1.0 / ((n - k) * h), "numerics.max_substep": h})
    assert shorter.substeps == n - k and shorter.substep == np.float64(h) or abs(shorter.substep - h) < 1e-15
    s0 = pl.initial_state(base, 1)
    b, _ = pl.plant_step(s0, [0.002, 0.0], delayed)
    ref, _ = pl.plant_step(s0, [0.002, 0.0], shorter)
    full, _ = pl.plant_step(s0, [0.002, 0.0], base)
    np.testing.assert_allclose(b[0, pl.S_X_M], ref[0, pl.S_X_M], rtol=1e-9)
    np.testing.assert_allclose(b[0, pl.S_X_M_DOT], ref[0, pl.S_X_M_DOT], rtol=1e-9)
    assert b[0, pl.S_X_M] < full[0, pl.S_X_M]  # the delay shows
    assert b[0, pl.S_X_M_REF_PREV] == 0.002  # the next frame holds this command for its first k substeps


def test_drive_bandwidth_filters_the_setpoint_to_first_order():
    import math

    import numpy as np

    from magnav_gym.params import profile, replace
    from magnav_gym.physics import plant as pl

    f = 5.0  # Hz
    p = replace(profile("P"), **{"drive.setpoint_bandwidth": f})
    s = pl.initial_state(p, 1)
    s, _ = pl.plant_step(s, [0.004, 0.3], p)
    T = p.control_period
    want = 1.0 - (1.0 - (-math.expm1(-2 * math.pi * f * p.substep))) ** p.substeps  # = 1 - exp(-2 pi f T)
    assert want == np.float64(1.0 - math.exp(-2 * math.pi * f * T)) or abs(want - (1 - math.exp(-2 * math.pi * f * T))) < 1e-12
    np.testing.assert_allclose(s[0, pl.S_X_M_REF_F], 0.004 * want, rtol=1e-12)
    np.testing.assert_allclose(s[0, pl.S_THETA_REF_F], 0.3 * want, rtol=1e-12)
    fast, _ = pl.plant_step(pl.initial_state(profile("P"), 1), [0.004, 0.3], profile("P"))
    assert s[0, pl.S_X_M] < fast[0, pl.S_X_M]  # a slower drive
