'''Magnetic force, force table and drag (docs/model.md §1.4, §1.5, §3.2, §3.3; acceptance tests §6.2, §6.3).

Geometry (docs/model.md §1.1): MO centre at (x, 0, r), magnet centre at (x_m, y_0, r - d); the force depends on
the offset rho = (dx, -y_0, d), dx = x - x_m, and on the tilt theta about +y. Units of the tables: 1e-7 N.
'''

from __future__ import annotations

import math

import numpy as np
import pytest

from magnav_gym.params import MU0, profile, replace
from magnav_gym.physics.field import field_H
from magnav_gym.physics.forces import (DRAG_LINEAR, DRAG_SCHILLER_NAUMANN, drag_coefficient, force_table,
                                       magnetic_force, wall_factor)

P = profile("P")
D = P.magnet.depth
FULL_SCALE = 2.5e-6  # N, docs/model.md §1.4

# docs/model.md §3.3: per row theta (deg), then the values (1e-7 N) at dx (mm) = DX_MM (wrapped after 9 values)
DX_MM = (-20, -15, -12, -10, -8, -6, -4, -2, 0, 2, 4, 6, 8, 10, 12, 15, 20)
FX_TABLE = """
 -90   1.22   1.32   0.96   0.56   0.17  -0.11  -0.21  -0.15   0.00
       0.15   0.21   0.11  -0.17  -0.56  -0.96  -1.32  -1.22
 -60   2.23   3.56   4.06   3.86   2.87   0.97  -1.47  -3.55  -4.56
      -4.51  -3.88  -3.08  -2.34  -1.76  -1.33  -0.90  -0.53
 -45   2.39   3.93   4.82   5.15   4.99   4.00   1.89  -1.24  -4.48
      -6.53  -6.85  -5.98  -4.69  -3.48  -2.50  -1.50  -0.65
 -30   2.47   4.04   4.90   5.26   5.31   4.87   3.74   1.75  -1.09
      -4.26  -6.75  -7.69  -7.14  -5.80  -4.36  -2.62  -1.06
 -15   2.49   4.24   5.08   5.32   5.19   4.65   3.65   2.18   0.26
      -2.00  -4.29  -6.10  -6.96  -6.74  -5.76  -3.91  -1.69
   0   2.27   4.43   5.62   5.92   5.64   4.76   3.41   1.77   0.00
      -1.77  -3.41  -4.76  -5.64  -5.92  -5.62  -4.43  -2.27
  15   1.69   3.91   5.76   6.74   6.96   6.10   4.29   2.00  -0.26
      -2.18  -3.65  -4.65  -5.19  -5.32  -5.08  -4.24  -2.49
  30   1.06   2.62   4.36   5.80   7.14   7.69   6.75   4.26   1.09
      -1.75  -3.74  -4.87  -5.31  -5.26  -4.90  -4.04  -2.47
  45   0.65   1.50   2.50   3.48   4.69   5.98   6.85   6.53   4.48
       1.24  -1.89  -4.00  -4.99  -5.15  -4.82  -3.93  -2.39
  60   0.53   0.90   1.33   1.76   2.34   3.08   3.88   4.51   4.56
       3.55   1.47  -0.97  -2.87  -3.86  -4.06  -3.56  -2.23
  90   1.22   1.32   0.96   0.56   0.17  -0.11  -0.21  -0.15   0.00
       0.15   0.21   0.11  -0.17  -0.56  -0.96  -1.32  -1.22
"""
FZ_TABLE = """
 -90  -2.20  -4.12  -5.27  -5.79  -6.00  -5.95  -5.76  -5.58  -5.50
      -5.58  -5.76  -5.95  -6.00  -5.79  -5.27  -4.12  -2.20
 -60  -2.77  -6.22  -9.65 -12.44 -15.19 -17.14 -17.37 -15.64 -12.68
      -9.58  -7.01  -5.12  -3.80  -2.90  -2.26  -1.60  -0.91
 -45  -2.73  -6.10  -9.48 -12.40 -15.77 -19.27 -22.15 -23.26 -21.67
     -17.72 -12.99  -8.88  -5.88  -3.88  -2.59  -1.47  -0.65
 -30  -2.63  -6.00  -9.21 -11.86 -14.86 -18.06 -21.17 -23.69 -24.82
     -23.74 -20.27 -15.40 -10.63  -6.89  -4.33  -2.14  -0.70
 -15  -2.36  -5.90  -9.27 -11.91 -14.69 -17.42 -19.88 -21.85 -23.02
     -23.05 -21.63 -18.71 -14.78 -10.69  -7.21  -3.67  -1.11
   0  -1.79  -5.24  -9.03 -12.12 -15.27 -18.08 -20.23 -21.56 -22.01
     -21.56 -20.23 -18.08 -15.27 -12.12  -9.03  -5.24  -1.79
  15  -1.11  -3.67  -7.21 -10.69 -14.78 -18.71 -21.63 -23.05 -23.02
     -21.85 -19.88 -17.42 -14.69 -11.91  -9.27  -5.90  -2.36
  30  -0.70  -2.14  -4.33  -6.89 -10.63 -15.40 -20.27 -23.74 -24.82
     -23.69 -21.17 -18.06 -14.86 -11.86  -9.21  -6.00  -2.63
  45  -0.65  -1.47  -2.59  -3.88  -5.88  -8.88 -12.99 -17.72 -21.67
     -23.26 -22.15 -19.27 -15.77 -12.40  -9.48  -6.10  -2.73
  60  -0.91  -1.60  -2.26  -2.90  -3.80  -5.12  -7.01  -9.58 -12.68
     -15.64 -17.37 -17.14 -15.19 -12.44  -9.65  -6.22  -2.77
  90  -2.20  -4.12  -5.27  -5.79  -6.00  -5.95  -5.76  -5.58  -5.50
      -5.58  -5.76  -5.95  -6.00  -5.79  -5.27  -4.12  -2.20
"""


def _parse(table):
    """[(theta_deg, {dx_mm: value})]; each table row (theta + 17 values) spans two text lines."""
    rows = np.array(table.split(), dtype=float).reshape(-1, 1 + len(DX_MM))
    return [(row[0], dict(zip(DX_MM, row[1:]))) for row in rows]


def _offsets(dx, y0=0.0, d=D):
    dx = np.atleast_1d(np.asarray(dx, float))
    return np.stack([dx, np.full_like(dx, -y0), np.full_like(dx, d)], axis=-1)


def test_force_above_magnet():
    """F(dx = 0, theta = 0, d = 22.5 mm) = (0, 0, -2.2009e-6) N +- 0.1 % (docs/model.md §3.2, §6.2)."""
    F = magnetic_force(_offsets(0.0), 0.0, P)[0]
    assert abs(F[2] - (-2.2009e-6)) < 1e-3 * 2.2009e-6
    assert abs(F[0]) < 1e-6 * abs(F[2]) and abs(F[1]) < 1e-6 * abs(F[2])


def test_force_constant_value():
    """force_constant = mu0 chi V M^2 with V = 4/3 pi r^3 (docs/model.md §3.2: mu0 chi V = 5.26e-16)."""
    v = 4.0 / 3.0 * math.pi * P.mo.radius**3
    assert P.force_constant == pytest.approx(MU0 * 0.1 * v * 0.6e5**2, rel=1e-14)
    assert MU0 * P.mo.chi_effective * P.mo.volume == pytest.approx(5.26e-16, rel=1e-3)


@pytest.mark.parametrize("component, table", [(0, FX_TABLE), (2, FZ_TABLE)], ids=["Fx", "Fz"])
def test_force_tables_exact(component, table):
    """Every entry (11 tilts x 17 offsets) of the docs/model.md §3.3 tables, exact force, to +- 0.01e-7 N.

    The printed values are rounded to 0.01e-7 N (rounding error <= 0.005e-7); measured max 0.0049e-7 N.
    """
    worst = 0.0
    for theta_deg, row in _parse(table):
        dx = np.array(list(row)) * 1e-3
        F = magnetic_force(_offsets(dx), math.radians(theta_deg), P)[:, component] / 1e-7
        err = np.abs(F - np.array(list(row.values())))
        worst = max(worst, err.max())
        assert err.max() <= 0.01, (theta_deg, dx[err.argmax()], F[err.argmax()])
    assert worst <= 0.0051  # tighter: only rounding of the printed digits remains


@pytest.mark.parametrize("component, table", [(0, FX_TABLE), (1, FZ_TABLE)], ids=["Fx", "Fz"])
def test_force_tables_lookup(component, table):
    """Same tables through the bilinear ForceTable (interpolation error <= 8.6e-5 * 2.5 uN = 0.002e-7 N)."""
    tab = force_table(P)
    for theta_deg, row in _parse(table):
        dx = np.array(list(row)) * 1e-3
        G = tab.lookup(dx, math.radians(theta_deg))[:, component] * P.force_constant / 1e-7
        assert np.abs(G - np.array(list(row.values()))).max() <= 0.01, theta_deg


def test_global_fx_maximum():
    """max F_x = 7.70e-7 N at theta = 31 deg, dx = -6.0 mm with F_z = -1.50e-6 N (docs/model.md §3.3)."""
    F = magnetic_force(_offsets(-6.0e-3), math.radians(31.0), P)[0]
    assert F[0] == pytest.approx(7.70e-7, abs=0.006e-7)
    assert F[2] == pytest.approx(-1.50e-6, abs=0.006e-6)


def test_force_equals_kelvin_form():
    """F = mu0 chi V (H . grad) H (Kelvin form, with the Jacobian of field_H by central differences) equals
    the implemented (mu0 chi V / 2) grad |H|^2; the two agree only because curl H = 0, and a factor-2 or
    sign error in either gives O(1) disagreement."""
    rng = np.random.default_rng(4)
    n = 40
    dx = rng.uniform(-0.03, 0.03, n)
    th = rng.uniform(-math.pi / 2, math.pi / 2, n)
    y0 = rng.uniform(-0.01, 0.01, n)
    sides = (P.magnet.side_x, P.magnet.side_y, P.magnet.side_z)
    M = P.magnet.magnetization
    k = MU0 * P.mo.chi_effective * P.mo.volume
    s = 1e-7
    for i in range(n):
        p = np.array([dx[i], -y0[i], D])  # magnet at the origin: the MO point is the offset
        H = field_H(p, (0, 0, 0), th[i], sides, M)
        jac = np.empty((3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = s
            jac[:, j] = (field_H(p + e, (0, 0, 0), th[i], sides, M)
                         - field_H(p - e, (0, 0, 0), th[i], sides, M)) / (2 * s)
        f_kelvin = k * jac @ H
        f = magnetic_force(p, th[i], P)
        assert np.linalg.norm(f - f_kelvin) < 1e-6 * np.linalg.norm(f_kelvin)


def test_symmetries():
    """F(dx, theta + pi) = F(dx, theta) (quadratic in M); F_x(-dx, -theta) = -F_x(dx, theta),
    F_z(-dx, -theta) = F_z(dx, theta) (mirror x -> -x). docs/model.md: checked to 6e-12 relative."""
    rng = np.random.default_rng(7)
    n = 300
    dx = rng.uniform(-0.04, 0.04, n)
    th = rng.uniform(-math.pi / 2, math.pi / 2, n)
    F = magnetic_force(_offsets(dx), th, P)
    Fpi = magnetic_force(_offsets(dx), th + math.pi, P)
    Fm = magnetic_force(_offsets(-dx), -th, P)
    scale = np.linalg.norm(F, axis=1).max()
    assert np.abs(Fpi - F).max() < 1e-9 * scale
    assert np.abs(Fm[:, 0] + F[:, 0]).max() < 1e-9 * scale
    assert np.abs(Fm[:, 2] - F[:, 2]).max() < 1e-9 * scale
    # the table must honour the theta period too (it stores [-pi/2, pi/2] only)
    tab = force_table(P)
    for shift in (math.pi, -math.pi, 2 * math.pi):
        np.testing.assert_allclose(tab.lookup(dx, th + shift), tab.lookup(dx, th), rtol=0,
                                   atol=1e-9 * np.abs(tab.lookup(dx, th)).max())


def test_lateral_force_zero_on_axis_plane():
    """F_y = 0 identically for y_0 = 0 (mirror y -> -y); with y_0 = 10 mm, F_y = 0.59 uN toward the magnet
    and F_z(0) = -1.21 uN (docs/model.md §3.2)."""
    rng = np.random.default_rng(8)
    dx = rng.uniform(-0.04, 0.04, 200)
    th = rng.uniform(-math.pi / 2, math.pi / 2, 200)
    F = magnetic_force(_offsets(dx), th, P)
    assert np.abs(F[:, 1]).max() <= 1e-12 * np.abs(F).max()
    py = replace(P, **{"magnet.y_offset": 0.01})
    Fy = magnetic_force(_offsets(0.0, y0=0.01), 0.0, py)[0]
    assert Fy[1] == pytest.approx(0.59e-6, abs=0.006e-6)  # MO at y = 0, magnet at +10 mm: pulled to +y
    assert Fy[2] == pytest.approx(-1.21e-6, abs=0.006e-6)


def test_table_vs_exact():
    """Bilinear table vs the closed form on 3000 random (dx in +-40 mm, theta in +-90 deg):
    max |G K - F| < 1e-4 of 2.5 uN per component (docs/model.md §1.4: <= 8.6e-5, mean 7.5e-6). Measured 8.5e-5."""
    rng = np.random.default_rng(9)
    n = 3000
    dx = rng.uniform(-0.04, 0.04, n)
    th = rng.uniform(-math.pi / 2, math.pi / 2, n)
    G = force_table(P).lookup(dx, th) * P.force_constant
    F = magnetic_force(_offsets(dx), th, P)[:, [0, 2]]
    err = np.abs(G - F).max(axis=1) / FULL_SCALE
    assert err.max() < 1e-4, err.max()
    assert err.mean() < 2e-5
    # on the grid nodes the table is the closed form itself
    tab = force_table(P)
    i, j = 137, 451
    Gn = tab.lookup(tab.dx[j], tab.theta[i]) * P.force_constant
    Fn = magnetic_force(_offsets(tab.dx[j]), tab.theta[i], P)[0, [0, 2]]
    np.testing.assert_allclose(Gn, Fn, rtol=1e-9, atol=1e-9 * FULL_SCALE)


def test_table_beyond_range_uses_dipole_far_field():
    """Outside the tabulated dx range (+-60 mm) the lookup falls back to the point-dipole far field:
    within 2 % of the closed form at the edge, and closer further out ((L/r)^4 for a cube)."""
    tab = force_table(P)
    for dx, rtol in ((np.array([-0.0605, 0.061]), 0.02), (np.array([-0.2, 0.2]), 2e-4)):
        G = tab.lookup(dx, 0.3) * P.force_constant
        F = magnetic_force(_offsets(dx), 0.3, P)[:, [0, 2]]
        np.testing.assert_allclose(G, F, rtol=rtol)
    inside = tab.lookup(np.array([0.0599]), 0.3) * P.force_constant
    edge = tab.lookup(np.array([0.0601]), 0.3) * P.force_constant
    np.testing.assert_allclose(inside, edge, rtol=0.03)  # no jump at the edge beyond the dipole error


def test_demagnetization_factor():
    """chi_e = chi / (1 + chi/3): every force component scales by 1/(1 + chi/3) = 0.9677 for chi = 0.1."""
    pd = replace(P, **{"mo.demagnetization": True})
    rng = np.random.default_rng(10)
    dx = rng.uniform(-0.03, 0.03, 50)
    th = rng.uniform(-math.pi / 2, math.pi / 2, 50)
    F = magnetic_force(_offsets(dx), th, P)
    Fd = magnetic_force(_offsets(dx), th, pd)
    np.testing.assert_allclose(Fd, F / (1.0 + 0.1 / 3.0), rtol=1e-12, atol=1e-25)
    assert pd.force_constant / P.force_constant == pytest.approx(1.0 / (1.0 + 0.1 / 3.0), rel=1e-14)


def test_force_scales_with_magnetization_squared():
    """F is quadratic in M (docs/model.md §3.2: M = 6e5 gives exactly 100x)."""
    p10 = replace(P, **{"magnet.magnetization": 6.0e5})
    off = _offsets([-0.009, 0.0, 0.004])
    np.testing.assert_allclose(magnetic_force(off, 0.5, p10), 100.0 * magnetic_force(off, 0.5, P),
                               rtol=1e-12, atol=1e-25)


def _drag(speed, p, wall=None, shear=None, law=None):
    f = p.fluid
    return drag_coefficient(
        speed, f.drag_coefficient, f.wall_factor if wall is None else wall,
        (DRAG_SCHILLER_NAUMANN if f.drag_law == "schiller_naumann" else DRAG_LINEAR) if law is None else law,
        f.shear_thinning if shear is None else shear, f.flow_index, f.reference_speed,
        f.speed_regularization, f.density, p.mo.radius)


def test_drag_linear_law():
    """Linear law: c = mu_F beta, independent of speed (F_dx = -beta mu_F u)."""
    for beta in (1.0, 3.0):
        for u in (0.0, 1e-4, 0.03, 0.5):
            assert _drag(u, P, wall=beta, shear=False, law=DRAG_LINEAR) == pytest.approx(
                P.fluid.drag_coefficient * beta, rel=1e-14)


@pytest.mark.parametrize("u", [0.0, 1e-3, 0.02])
def test_drag_shear_thinning(u):
    """Power-law surrogate mu_eff = mu_F ((|u| + eps_u)/u_ref)^(n - 1), n = 0.75, u_ref = 1e-3 m/s,
    eps_u = 1e-4 m/s."""
    ps = replace(P, **{"fluid.shear_thinning": True})
    expected = P.fluid.drag_coefficient * ((u + 1e-4) / 1e-3) ** (0.75 - 1.0)
    assert _drag(u, ps) == pytest.approx(expected, rel=1e-12)


def test_drag_schiller_naumann():
    """Profile R: c = 6 pi mu r beta0 (1 + 0.15 Re^0.687), Re = 2 rho_f r |u| / mu; Stokes limit at
    Re -> 0."""
    pr = profile("R")
    mu = pr.viscosity
    assert mu == pytest.approx(1e-3, rel=1e-12)
    c0 = pr.fluid.drag_coefficient * pr.fluid.wall_factor
    assert _drag(0.0, pr) == pytest.approx(c0, rel=1e-14)
    u = 0.028
    re = 2 * 1000.0 * 1e-3 * u / mu  # = 56, docs/model.md C6
    assert _drag(u, pr) == pytest.approx(c0 * (1 + 0.15 * re**0.687), rel=1e-12)


def test_wall_factor():
    """beta(delta) = 1 + (beta0 - 1) delta_min / max(delta, delta_min): beta0 in contact, -> 1 far away."""
    assert wall_factor(0.0, 3.0, 5e-6) == pytest.approx(3.0)
    assert wall_factor(-1e-7, 3.0, 5e-6) == pytest.approx(3.0)
    assert wall_factor(5e-5, 3.0, 5e-6) == pytest.approx(1.2)
    assert wall_factor(1.0, 3.0, 5e-6) == pytest.approx(1.0 + 2.0 * 5e-6, rel=1e-14)


def test_net_weight():
    """W = m g (1 - rho_f / rho_nom) = 6.19e-8 N (docs/model.md §1.10, C1)."""
    assert P.weight == pytest.approx(1.05e-8 * 9.81 * (1 - 1000.0 / 2506.0), rel=1e-14)
    assert P.weight == pytest.approx(6.19e-8, rel=1e-3)


def test_drag_and_viscous_torque_in_plant():
    """Drag enters the plant with the right sign and the rotational torque T_d = -(4/3) beta0 mu_F r^2 phi':
    a MO rolling freely far from the magnet (dx = -1.06 m, k_r = 0) obeys (m + J/r^2) x'' = -mu_F x' + T_d / r
    = -mu_F (1 + 4/3) x', i.e. x'' = -lambda x' with lambda = (7/3) mu_F / (m + J/r^2); explicit in the
    force, the update gives x'_k = x'_0 (1 - h lambda)^k."""
    from magnav_gym.physics import plant as pl
    from magnav_gym.physics.contact import ROLL

    p = replace(P, **{"fluid.drag_coefficient": 1e-7, "contact.rolling_k0": 0.0,
                      "contact.rolling_gamma": 0.0})
    m, J, r = p.mo.mass, p.mo.inertia, p.mo.radius
    s = pl.initial_state(p, 1, x0=-1.0, x_m0=0.06)
    s[0, pl.S_X_DOT], s[0, pl.S_PHI_DOT], s[0, pl.S_REGIME] = 0.01, 0.01 / r, ROLL
    s2, d = pl.plant_step(s, np.array([0.06, 0.0]), p)
    lam = 1e-7 * (1 + 4.0 / 3.0) / (m + J / r**2)
    expected = 0.01 * (1 - p.substep * lam) ** p.substeps
    assert s2[0, pl.S_REGIME] == ROLL
    assert s2[0, pl.S_X_DOT] == pytest.approx(expected, rel=1e-6)
    assert s2[0, pl.S_X_DOT] == pytest.approx(0.01 * math.exp(-lam * p.control_period), rel=0.02)


def test_kernel_cached_cell_equals_lookup():
    """The plant keeps the table's bilinear patch across substeps (reloading it on leaving the cell): the
    force it applies equals ``ForceTable.lookup`` at the end-of-frame pose, frame after frame, while the MO
    and the tilting magnet cross many cells (and the far-field edge)."""
    from magnav_gym.physics import plant as pl

    tab = force_table(P)
    s = pl.initial_state(P, 1, x0=0.0)
    for k in range(60):
        cmd = np.array([0.02 * math.sin(0.3 * k), 0.8 * math.sin(0.2 * k)])
        s, d = pl.plant_step(s, cmd, P)
        # the last substep's force acts at the MO position before its update x += h x' (semi-implicit)
        dx, th = s[0, pl.S_X] - P.substep * s[0, pl.S_X_DOT] - s[0, pl.S_X_M], s[0, pl.S_THETA_M]
        g = tab.lookup(dx, th) * P.force_constant
        np.testing.assert_allclose([d[0, pl.D_F_MX], d[0, pl.D_F_MZ]], g, rtol=1e-9, atol=1e-12 * FULL_SCALE)
    # beyond the table: the same far field in the kernel and in lookup()
    s = pl.initial_state(P, 1, x0=-0.015, x_m0=0.055)
    s, d = pl.plant_step(s, np.array([0.055, 0.3]), P)
    dx = s[0, pl.S_X] - s[0, pl.S_X_M]
    assert dx < -0.06
    np.testing.assert_allclose(d[0, pl.D_F_MX], tab.lookup(dx, s[0, pl.S_THETA_M])[0] * P.force_constant, rtol=1e-9)
