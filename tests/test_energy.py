"""Energy conservation of conservative MO motion over a fixed magnet (docs/model.md §6.6).

With drag 0 (fluid.drag_coefficient = 0), rolling resistance 0 (k_r0 = gamma = 0) and static friction able to
hold pure rolling (the required |F_fr| = (2/7)|F_mx| stays <= 0.13 N < k_frS N, N the normal load), the
contact force does no work and the magnetic force F_m = (K/2) grad |h|^2 (K = force_constant, h = H/M) is
conservative, so

    E = m x'^2 / 2 + J phi'^2 / 2 - (K / 2) |h(x)|^2        (U = -(K/2)|h|^2, since F = -grad U)

must be constant. The magnet is held fixed with the lag drive (command = x_m), the MO starts at rest at
dx = x - x_m = -10 mm and rolls back and forth through the well above the magnet (amplitude 10 mm,
~0.7 m/s peak) for 0.4 s, with the exact force model and h = 2e-5 s.

Measured (semi-implicit Euler + the regime logic): the energy error is a bounded O(h) oscillation, not a
drift: max |E - E0| = 7.4e-4 of the peak kinetic energy at h = 2e-5 s (3.7e-3 at 1e-4 s, 1.5e-3 at 4e-5 s,
3.7e-4 at 1e-5 s). At the turning points, where the ROLL -> REST -> ROLL switch zeroes a one-substep speed,
E - E0 = -3.8e-6, -7.7e-6, -1.2e-5 at t = 0.23, 0.47, 0.70 s (a loss of ~1.6e-5 per second).
Bounds: max |E - E0| < 1e-3 of the kinetic scale (the brief's bound; it holds), first-order convergence
in h, and |E - E0| < 2e-4 at turning points over 0.8 s. Mutations measured by scaling the packed force
constant: a wrong sign of F_m (repulsion, the MO runs away) gives max |E - E0| = 2.3 of the kinetic scale,
a factor 2 gives 0.5, a factor 0.5 gives 1.0 -- all >= 500x the bound.
"""

from __future__ import annotations

import numpy as np

from magnav_gym.params import profile, replace
from magnav_gym.physics import plant as pl
from magnav_gym.physics.contact import REST, ROLL
from magnav_gym.physics.field import field_H

X_M = 0.010  # magnet position; MO starts at 0 -> dx = -10 mm


def _params(max_substep, force_model="exact"):
    return replace(profile("P"), **{
        "fluid.drag_coefficient": 0.0, "contact.rolling_k0": 0.0, "contact.rolling_gamma": 0.0,
        "drive.model": "lag", "numerics.force_model": force_model, "numerics.max_substep": max_substep})


def _energy(s, p):
    x, xd, z, phid = s[pl.S_X], s[pl.S_X_DOT], s[pl.S_Z], s[pl.S_PHI_DOT]
    mg = p.magnet
    h = field_H(np.array([x, 0.0, z]), (s[pl.S_X_M], mg.y_offset, p.magnet_z), s[pl.S_THETA_M],
                (mg.side_x, mg.side_y, mg.side_z), mg.magnetization) / mg.magnetization
    kin = 0.5 * p.mo.mass * xd**2 + 0.5 * p.mo.inertia * phid**2
    return kin - 0.5 * p.force_constant * float(h @ h), kin


def _run(p, duration=0.4):
    s = pl.initial_state(p, 1, x0=0.0, x_m0=X_M)
    e0, _ = _energy(s[0], p)
    es, ks, xs, regs, ffr, ns = [], [], [], [], [], []
    for _ in range(int(round(duration * p.sensor.camera_rate))):
        s, d = pl.plant_step(s, np.array([X_M, 0.0]), p)
        e, k = _energy(s[0], p)
        es.append(e)
        ks.append(k)
        xs.append(s[0, pl.S_X])
        regs.append(d[0, pl.D_REGIME])
        ffr.append(d[0, pl.D_F_FR])
        ns.append(d[0, pl.D_N])
        assert s[0, pl.S_X_M] == X_M  # the magnet really is fixed
    return e0, np.array(es), np.array(ks), np.array(xs), np.array(regs), np.array(ffr), np.array(ns)


def test_energy_conserved_fixed_magnet():
    p = _params(2e-5)
    e0, es, ks, xs, regs, ffr, ns = _run(p)
    kscale = ks.max()
    # the motion is the intended one: a full swing through the well, pure rolling, no slip
    assert np.ptp(xs) > 0.018 and xs.max() - X_M > 0.009
    assert kscale > 3e-9  # ~ (K/2)(|h(0)|^2 - |h(-10 mm)|^2) = 3.5e-9 J
    assert np.all(np.isin(regs, (REST, ROLL)))
    assert np.all(np.abs(ffr) <= p.contact.static_friction * ns)
    drift = np.abs(es - e0).max() / kscale
    assert drift < 1e-3, f"max |E - E0| / K_max = {drift:.2e}"


def test_energy_error_is_first_order_in_h():
    """Halving h halves the energy error (symplectic-Euler O(h) oscillation): ratio in [1.6, 2.4] from
    4e-5 to 2e-5 s. A non-conservative force or a missing term would leave an h-independent error."""
    errs = []
    for h in (4e-5, 2e-5):
        e0, es, ks, *_ = _run(_params(h))
        errs.append(np.abs(es - e0).max() / ks.max())
    assert 1.6 < errs[0] / errs[1] < 2.4, errs


def test_energy_table_force_model():
    """The bilinear table (error <= 8.6e-5 of full scale) is conservative enough for the same bound."""
    p = _params(2e-5, "table")
    e0, es, ks, *_ = _run(p)
    assert np.abs(es - e0).max() / ks.max() < 1e-3


def test_energy_at_turning_point():
    """Near a turning point (kinetic energy < 1 % of its maximum) E(t) - E0 measures the secular drift only:
    < 2e-4 of the kinetic scale over 0.8 s (frame ends hit turning points only every ~0.23 s)."""
    p = _params(2e-5)
    e0, es, ks, *_ = _run(p, duration=0.8)
    turning = ks < 0.01 * ks.max()
    assert turning.sum() >= 2
    assert np.abs(es[turning] - e0).max() / ks.max() < 2e-4
    # the drift is a loss (the REST switch at a turning point can only remove kinetic energy)
    assert np.all(es[turning] - e0 <= 1e-6 * ks.max())
