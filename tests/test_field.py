"""Closed-form cuboid field (docs/model.md §1.3, §3.1, acceptance test §6.1).

The field kernels are checked against an independent implementation (magpylib), against printed spot
values, against the far-field dipole limit and against Maxwell's equations outside the magnet
(div H = 0, curl H = 0). All errors are relative, so the tests fail on any sign, swap or factor error.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from magnav_gym.params import MU0
from magnav_gym.physics.field import cuboid_h_local, field_H

magpylib = pytest.importorskip("magpylib")
Rotation = pytest.importorskip("scipy.spatial.transform").Rotation

M = 0.6e5  # A/m, Profile P
CUBE = (0.02, 0.02, 0.02)


def _rot(theta):
    return Rotation.from_rotvec((0.0, theta, 0.0))


def _points_outside(rng, n, sides, position, theta, r_min=0.010, r_max=0.040, margin=0.0):
    """n random world points at centre distance in [r_min, r_max], outside the (tilted) magnet by `margin`."""
    half = 0.5 * np.asarray(sides)
    out = np.empty((0, 3))
    rot = _rot(theta)
    while out.shape[0] < n:
        d = rng.normal(size=(4 * n, 3))
        d *= (rng.uniform(r_min, r_max, size=4 * n) / np.linalg.norm(d, axis=1))[:, None]
        local = rot.inv().apply(d)
        outside = np.any(np.abs(local) > half + margin, axis=1)
        out = np.vstack([out, d[outside]])
    return out[:n] + np.asarray(position)


def _magpylib_H(points, sides, position, theta):
    """magpylib's H, rescaled from its CODATA mu0 to ours (docs/model.md §1.3 note ii).

    magpylib takes the polarization J = MU0 M and returns H = J h / mu0_codata; our H = M h.
    """
    mag = magpylib.magnet.Cuboid(polarization=(0.0, 0.0, MU0 * M), dimension=sides, position=position,
                                 orientation=_rot(theta))
    return mag.getH(points) * (magpylib.mu_0 / MU0)


@pytest.mark.parametrize(
    "sides, position, theta",
    [
        (CUBE, (0.0, 0.0, 0.0), 0.0),
        ((0.02, 0.01, 0.005), (0.0, 0.0, 0.0), 0.0),  # a != b: catches the a<->b swap in H_y
        ((0.006, 0.03, 0.012), (0.0, 0.0, 0.0), 0.0),
        (CUBE, (0.003, -0.002, -0.0215), 0.3),  # tilted and shifted
        (CUBE, (-0.01, 0.005, 0.001), -0.6),
        ((0.02, 0.01, 0.005), (0.01, 0.005, -0.002), 1.0),
    ],
)
def test_field_matches_magpylib(sides, position, theta):
    """max_i |H_i - H_magpylib,i| / |H_magpylib,i| < 1e-8 on 1500 points 10-40 mm from the centre, outside.

    Measured: <= 7e-14 (round-off) for every case once magpylib's CODATA mu0 is rescaled to 4 pi 1e-7.
    """
    rng = np.random.default_rng(abs(hash((sides, position, theta))) % 2**32)
    pts = _points_outside(rng, 1500, sides, position, theta)
    ref = _magpylib_H(pts, sides, position, theta)
    got = field_H(pts, position, theta, sides, M)
    err = np.linalg.norm(got - ref, axis=1) / np.linalg.norm(ref, axis=1)
    assert err.max() < 1e-8, f"max relative error {err.max():.3e}"


def test_field_shape_and_local_kernel_consistent():
    """field_H keeps the (..., 3) shape and equals M * cuboid_h_local (untilted magnet at the origin)."""
    rng = np.random.default_rng(5)
    pts = _points_outside(rng, 24, CUBE, (0, 0, 0), 0.0).reshape(2, 4, 3, 3)
    H = field_H(pts, (0, 0, 0), 0.0, CUBE, M)
    assert H.shape == pts.shape
    for p, h in zip(pts.reshape(-1, 3), H.reshape(-1, 3)):
        hl = np.array(cuboid_h_local(p[0], p[1], p[2], 0.01, 0.01, 0.01))
        np.testing.assert_allclose(h, M * hl, rtol=1e-14, atol=1e-12)


# (point in mm) -> (H_x, H_y, H_z) in A/m, docs/model.md §3.1 (20 mm cube, M = 0.6e5 A/m)
SPOT = [
    ((0, 0, 11), (0, 0, 23759.576)),
    ((0, 0, 15), (0, 0, 15067.320)),
    ((0, 0, 20), (0, 0, 8086.943)),
    ((0, 0, 30), (0, 0, 2721.557)),
    ((0, 0, 40), (0, 0, 1178.314)),
    ((15, 0, 15), (6300.529, 0, 1834.947)),
    ((20, 5, -20), (-2402.291, -562.840, 729.486)),
    ((30, 0, 0), (0, 0, -1360.779)),
    ((0, 10, -25), (0, -1897.824, 3085.042)),
]


@pytest.mark.parametrize("point_mm, H_ref", SPOT)
def test_spot_values(point_mm, H_ref):
    """Printed spot values of docs/model.md §3.1 to 1e-3 A/m (they are printed to 3 decimals)."""
    H = field_H(np.array(point_mm, float) * 1e-3, (0, 0, 0), 0.0, CUBE, M)
    np.testing.assert_allclose(H, H_ref, rtol=0, atol=1e-3)


def test_on_axis_textbook_formula():
    """On-axis B_z(z_f) = (J/pi)[g(z_f) - g(z_f + 2c)], g(z) = atan(ab / (z sqrt(a^2 + b^2 + z^2))), with z_f
    the distance from the top face (docs/model.md §3.1), for a non-cubic magnet."""
    a, b, c = 0.01, 0.005, 0.0025
    zf = np.array([0.5, 1, 5, 10, 20, 30]) * 1e-3
    H = field_H(np.stack([0 * zf, 0 * zf, zf + c], axis=1), (0, 0, 0), 0.0, (2 * a, 2 * b, 2 * c), M)

    def g(z):
        return np.arctan(a * b / (z * np.sqrt(a * a + b * b + z * z)))

    Hz = (M / math.pi) * (g(zf) - g(zf + 2 * c))
    np.testing.assert_allclose(H[:, 2], Hz, rtol=1e-12)
    np.testing.assert_allclose(H[:, :2], 0.0, atol=1e-9 * M)


@pytest.mark.parametrize("sides", [CUBE, (0.02, 0.01, 0.005), (0.006, 0.03, 0.012)])
@pytest.mark.parametrize("dist", [0.3, 0.6, 1.0])
def test_far_field_is_dipole(sides, dist):
    """|r| >> size: H -> (1/4 pi)(3 (m.r^) r^ - m)/|r|^3 with m = M V z^ (V = full volume).

    The first correction is the l = 3 multipole, relative size ~ (L/|r|)^2 (measured coefficient 0.49 with
    L the longest side); the cube has no l = 3 term by symmetry and converges as (L/|r|)^4 (coefficient
    0.25), i.e. 5e-6 at 0.3 m. Bounds: 1.0 (L/|r|)^2 for every magnet, and 1e-3 for the cube.
    """
    rng = np.random.default_rng(int(dist * 100) + len(set(sides)))
    d = rng.normal(size=(400, 3))
    p = dist * d / np.linalg.norm(d, axis=1)[:, None]
    H = field_H(p, (0, 0, 0), 0.0, sides, M)
    m = np.array([0.0, 0.0, M * np.prod(sides)])
    rr = np.linalg.norm(p, axis=1)[:, None]
    Hd = (3.0 * (p @ m)[:, None] * p / rr**2 - m) / (4.0 * math.pi * rr**3)
    err = np.linalg.norm(H - Hd, axis=1) / np.linalg.norm(Hd, axis=1)
    L = max(sides)
    assert err.max() < 1.0 * (L / dist) ** 2
    if len(set(sides)) == 1:
        assert err.max() < 1e-3
        assert err.max() < 0.5 * (L / dist) ** 4


@pytest.mark.parametrize(
    "sides, position, theta",
    [(CUBE, (0, 0, 0), 0.0), ((0.02, 0.01, 0.005), (0.002, 0.0, -0.01), 0.7),
     ((0.006, 0.03, 0.012), (0, 0, 0), -1.2)],
)
def test_maxwell_outside(sides, position, theta):
    """Outside the magnet div H = 0 and curl H = 0, i.e. trace(dH/dp) = 0 and dH/dp symmetric.

    Jacobian by central differences (step 0.2 um; truncation ~ (0.2 um / 0.5 mm)^2 = 2e-7 relative near the
    surface) at 300 points at least 0.5 mm outside the magnet. |trace| and |J - J^T| relative to the
    Frobenius norm of J < 1e-6. Measured: div 1.4e-8, curl 4.9e-8.
    """
    rng = np.random.default_rng(11)
    pts = _points_outside(rng, 300, sides, position, theta, margin=5e-4)
    s = 2e-7
    jac = np.empty((pts.shape[0], 3, 3))
    for k in range(3):
        e = np.zeros(3)
        e[k] = s
        jac[:, :, k] = (field_H(pts + e, position, theta, sides, M)
                        - field_H(pts - e, position, theta, sides, M)) / (2 * s)
    norm = np.linalg.norm(jac, axis=(1, 2))
    div = np.abs(np.trace(jac, axis1=1, axis2=2)) / norm
    curl = np.linalg.norm(jac - np.transpose(jac, (0, 2, 1)), axis=(1, 2)) / norm
    assert div.max() < 1e-6, f"div H relative {div.max():.2e}"
    assert curl.max() < 1e-6, f"curl H relative {curl.max():.2e}"


def test_inside_is_B_over_mu0_minus_M():
    """Inside the magnet field_H returns H = B/mu0 - M (documented); magpylib does the same."""
    rng = np.random.default_rng(2)
    pts = rng.uniform(-0.009, 0.009, size=(200, 3))
    ref = _magpylib_H(pts, CUBE, (0, 0, 0), 0.0)
    got = field_H(pts, (0, 0, 0), 0.0, CUBE, M)
    err = np.linalg.norm(got - ref, axis=1) / np.linalg.norm(ref, axis=1)
    assert err.max() < 1e-8
