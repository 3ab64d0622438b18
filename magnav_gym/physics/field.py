"""Closed-form H field of a uniformly magnetised cuboid, and its pose layer (docs/model.md §1.3).

Surface-charge (Coulombian) model of a cuboid with half sides (a, b, c), centred at the origin, edges along
the axes, magnetised along +z. Sources: Yang, Supercond. Sci. Technol. 3:591 (1990); Engel-Herbert &
Hesjedal, J. Appl. Phys. 97:074504 (2005); Camacho & Sosa, Rev. Mex. Fis. E 59:8 (2013). The expressions
are indeterminate on the extensions of the edges; as in Cichon, IEEE Sensors J. 19:2509 (2019) (and
magpylib's cuboid core, BSD-3, whose evaluation order this follows) every point is first mapped by the
field's parities into the octant x >= 0, y <= 0, z <= 0, where the formulas are stable, and the signs are
restored afterwards. For a z-magnetised cuboid H_x is odd in x and z, H_y odd in y and z, H_z even in all.

Kernels return h = H / M (dimensionless); multiply by M for A/m. Lengths in metres, angles in radians.
Magnet tilt theta about +y: M_vec = M (sin theta, 0, cos theta) (docs/model.md §1.1).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..params import UserInputError

_INV4PI = 1.0 / (4.0 * math.pi)


@nb.njit(cache=True, inline="always")
def _ln(v):
    # log of a product of positive terms; 0 only on the excluded edge extensions
    return math.log(v) if v > 0.0 else 0.0


@nb.njit(cache=True)
def cuboid_h_local(x, y, z, a, b, c):
    """h = H/M of a +z-magnetised cuboid (half sides a, b, c) at (x, y, z) in its own frame."""
    sx = 1.0
    sy = 1.0
    sz = 1.0
    if x < 0.0:
        x = -x
        sx = -1.0
    if y > 0.0:
        y = -y
        sy = -1.0
    if z > 0.0:
        z = -z
        sz = -1.0
    xma = x - a
    xpa = x + a
    ymb = y - b
    ypb = y + b
    zmc = z - c
    zpc = z + c
    xma2 = xma * xma
    xpa2 = xpa * xpa
    ymb2 = ymb * ymb
    ypb2 = ypb * ypb
    zmc2 = zmc * zmc
    zpc2 = zpc * zpc
    mmm = math.sqrt(xma2 + ymb2 + zmc2)
    pmp = math.sqrt(xpa2 + ymb2 + zpc2)
    pmm = math.sqrt(xpa2 + ymb2 + zmc2)
    mmp = math.sqrt(xma2 + ymb2 + zpc2)
    mpm = math.sqrt(xma2 + ypb2 + zmc2)
    ppp = math.sqrt(xpa2 + ypb2 + zpc2)
    ppm = math.sqrt(xpa2 + ypb2 + zmc2)
    mpp = math.sqrt(xma2 + ypb2 + zpc2)
    ff2x = _ln((xma + mmm) * (xpa + ppm) * (xpa + pmp) * (xma + mpp)) - _ln(
        (xpa + pmm) * (xma + mpm) * (xma + mmp) * (xpa + ppp))
    ff2y = _ln((-ymb + mmm) * (-ypb + ppm) * (-ymb + pmp) * (-ypb + mpp)) - _ln(
        (-ymb + pmm) * (-ypb + mpm) * (ymb - mmp) * (ypb - ppp))
    ff1z = (math.atan2(xma * ymb, zmc * mmm) - math.atan2(xpa * ymb, zmc * pmm)
            - math.atan2(xma * ypb, zmc * mpm) + math.atan2(xpa * ypb, zmc * ppm)
            - math.atan2(xma * ymb, zpc * mmp) + math.atan2(xpa * ymb, zpc * pmp)
            + math.atan2(xma * ypb, zpc * mpp) - math.atan2(xpa * ypb, zpc * ppp))
    hx = ff2y * _INV4PI * sx * sz
    hy = -ff2x * _INV4PI * sy * sz
    hz = ff1z * _INV4PI
    # inside the magnet B = mu0 (H + M): H = B/mu0 - M along the magnetisation axis
    if abs(x) < a and abs(y) < b and abs(z) < c:
        hz -= 1.0
    return hx, hy, hz


@nb.njit(cache=True)
def magnet_h_world(px, py, pz, xm, ym, zm, theta, a, b, c):
    """h = H/M at world point p for the magnet centred at (xm, ym, zm), tilted by theta about +y.

    H_world(p) = R_y(theta) H_0(R_y(theta)^T (p - r_m)).
    """
    ct = math.cos(theta)
    st = math.sin(theta)
    dx = px - xm
    dy = py - ym
    dz = pz - zm
    # R^T d, with R_y = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    lx = ct * dx - st * dz
    lz = st * dx + ct * dz
    hx, hy, hz = cuboid_h_local(lx, dy, lz, a, b, c)
    return ct * hx + st * hz, hy, -st * hx + ct * hz


@nb.njit(cache=True)
def h2_local(x, y, z, a, b, c):
    """|h|^2 in the magnet frame."""
    hx, hy, hz = cuboid_h_local(x, y, z, a, b, c)
    return hx * hx + hy * hy + hz * hz


@nb.njit(cache=True)
def grad_h2_world(dx, dy, dz, theta, a, b, c, step):
    """World-frame gradient of |h|^2 at offset (dx, dy, dz) = p - r_m from a magnet tilted by theta.

    |H|^2 is invariant under the rotation, so grad_p |H|^2 = R grad_l |H_0|^2. Fourth-order central
    differences with step `step` (truncation ~ (step/L)^4; 1e-5 m gives ~1e-12 at L ~ 10 mm).
    """
    ct = math.cos(theta)
    st = math.sin(theta)
    lx = ct * dx - st * dz
    lz = st * dx + ct * dz
    ly = dy
    g = np.empty(3)
    for k in range(3):
        ex = 1.0 if k == 0 else 0.0
        ey = 1.0 if k == 1 else 0.0
        ez = 1.0 if k == 2 else 0.0
        f1p = h2_local(lx + step * ex, ly + step * ey, lz + step * ez, a, b, c)
        f1m = h2_local(lx - step * ex, ly - step * ey, lz - step * ez, a, b, c)
        f2p = h2_local(lx + 2 * step * ex, ly + 2 * step * ey, lz + 2 * step * ez, a, b, c)
        f2m = h2_local(lx - 2 * step * ex, ly - 2 * step * ey, lz - 2 * step * ez, a, b, c)
        g[k] = (8.0 * (f1p - f1m) - (f2p - f2m)) / (12.0 * step)
    return ct * g[0] + st * g[2], g[1], -st * g[0] + ct * g[2]


@nb.njit(cache=True)
def _field_many(points, xm, ym, zm, theta, a, b, c, out):
    for i in range(points.shape[0]):
        hx, hy, hz = magnet_h_world(points[i, 0], points[i, 1], points[i, 2], xm, ym, zm, theta, a, b, c)
        out[i, 0] = hx
        out[i, 1] = hy
        out[i, 2] = hz


def field_H(points, magnet_position, theta: float, sides, magnetization: float) -> np.ndarray:
    """H (A/m) of the tilted cuboid magnet at world points.

    Args:
        points: array (..., 3) of world points (m).
        magnet_position: (x_m, y_m, z_m) of the magnet centre (m).
        theta: tilt about +y (rad); theta > 0 turns the north pole toward +x.
        sides: full edge lengths (2a, 2b, 2c) (m).
        magnetization: M (A/m) along the magnet's own z axis.

    Returns H with the shape of ``points``. Inside the magnet H = B/mu0 - M.
    """
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64))
    shape = pts.shape
    if shape[-1] != 3:
        raise UserInputError(f"points must have shape (..., 3), got {shape}")
    flat = pts.reshape(-1, 3)
    out = np.empty_like(flat)
    xm, ym, zm = (float(v) for v in magnet_position)
    a, b, c = (0.5 * float(s) for s in sides)
    _field_many(flat, xm, ym, zm, float(theta), a, b, c, out)
    return (out * magnetization).reshape(shape)
