"""Field and magnetic force of the four-axis magnet of MagNav-Lumen (docs/model.md §7).

Pose (x_m, y_m, psi, theta): the magnet centre at r_m = (x_m, y_m, z_m), z_m = ``PlantParams.magnet_z`` as in
MagNav-v0; yaw psi about the world z axis, then tilt theta about the magnet's own (yawed) y axis:

    R(psi, theta) = R_z(psi) R_y(theta),   M_vec = M R e_z = M (sin th cos psi, sin th sin psi, cos th)
    H(p) = M R h_0(R^T (p - r_m))                                   (h_0: ``field.cuboid_h_local``)
    F(p) = mu0 chi_e V (H . grad) H = K (1/2) grad |h|^2,   K = ``PlantParams.force_constant``

psi = 0 is MagNav-v0's pose exactly (R = R_y(theta)); the field is then MagNav-v0's bit for bit (the offset
is turned by R_z(psi)^T into the magnet's yaw frame and handed to ``field.magnet_h_world``).

The force uses the analytic Jacobian of the cuboid field (``cuboid_jacobian_local``), not finite
differences: (1/2) grad |h|^2 = J^T h = J h (J symmetric outside the magnet), so F = K R J_0 h_0 at the
magnet-frame point. At psi = 0 it agrees with MagNav-v0's fourth-order differences (``forces.magnetic_force``)
to their round-off (measured: 8e-11 relative per point at worst, median 6e-12; the differences divide |h|^2's
~1e-14 relative round-off by the 10 um step), and it costs two field-sized evaluations instead of twelve
(benchmarks/bench_lumen_force.py measures the ratio).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..params import PlantParams, UserInputError
from .field import cuboid_h_local, magnet_h_world

_INV4PI = 1.0 / (4.0 * math.pi)


@nb.njit(cache=True, inline="always")
def to_yaw_frame(dx, dy, psi):
    """R_z(psi)^T (dx, dy): a world offset in the magnet's yaw frame (along, across)."""
    cp = math.cos(psi)
    sp = math.sin(psi)
    return cp * dx + sp * dy, cp * dy - sp * dx


@nb.njit(cache=True, inline="always")
def from_yaw_frame(u, v, psi):
    """R_z(psi) (u, v): a yaw-frame vector back in the world frame."""
    cp = math.cos(psi)
    sp = math.sin(psi)
    return cp * u - sp * v, sp * u + cp * v


@nb.njit(cache=True)
def lumen_h_world(px, py, pz, xm, ym, zm, psi, theta, a, b, c):
    """h = H/M at world point p from the magnet centred at (xm, ym, zm) with yaw psi and tilt theta."""
    u, v = to_yaw_frame(px - xm, py - ym, psi)
    hu, hv, hz = magnet_h_world(u, v, pz, 0.0, 0.0, zm, theta, a, b, c)
    hx, hy = from_yaw_frame(hu, hv, psi)
    return hx, hy, hz


@nb.njit(cache=True, inline="always")
def _edge_term(p, q1, q2, w):
    """q / ((p^2 + w^2) rho) from q = q2 to q = q1, rho = sqrt(p^2 + q^2 + w^2).

    With q1, q2 of one sign (the point beyond the face's q span, e.g. on an edge's extension where
    p = w = 0) the difference is rewritten without the cancellation as
    (q1^2 - q2^2) / (rho1 rho2 (q1 rho2 + q2 rho1)); otherwise p = w = 0 is the edge itself.
    """
    s = p * p + w * w
    r1 = math.sqrt(s + q1 * q1)
    r2 = math.sqrt(s + q2 * q2)
    if q1 * q2 > 0.0:
        return (q1 * q1 - q2 * q2) / (r1 * r2 * (q1 * r2 + q2 * r1))
    return (q1 / r1 - q2 / r2) / s


@nb.njit(cache=True)
def cuboid_jacobian_local(x, y, z, a, b, c):
    """dh_i/dx_j of the +z-magnetised cuboid at (x, y, z) in its own frame (1/m), as
    (J_xx, J_xy, J_xz, J_yy, J_yz, J_zz); J is symmetric and traceless outside the magnet.

    Each face z' = +-c carries the charge +-M; its field (1/4 pi) int (r - r') / |r - r'|^3 dA' has the
    x derivative [int dv (u, v, w) / rho^3] between u = x - a and x + a (u = x - x', v = y - y', w = z - z'),
    with int v / rho^3 dv = -1 / rho and int dv / rho^3 = v / ((u^2 + w^2) rho); likewise in y. J_zz
    follows from div h = 0. Inside the magnet h = b - 1 (z) has the same Jacobian.
    """
    up = x + a
    um = x - a
    vp = y + b
    vm = y - b
    jxx = 0.0
    jyy = 0.0
    jxy = 0.0
    jxz = 0.0
    jyz = 0.0
    for f in range(2):
        sg = 1.0 if f == 0 else -1.0
        w = z - c if f == 0 else z + c
        tup = _edge_term(up, vp, vm, w)
        tum = _edge_term(um, vp, vm, w)
        tvp = _edge_term(vp, up, um, w)
        tvm = _edge_term(vm, up, um, w)
        jxx += sg * (up * tup - um * tum)
        jxz += sg * w * (tup - tum)
        jyy += sg * (vp * tvp - vm * tvm)
        jyz += sg * w * (tvp - tvm)
        w2 = w * w
        jxy -= sg * (1.0 / math.sqrt(up * up + vp * vp + w2) - 1.0 / math.sqrt(up * up + vm * vm + w2)
                     - 1.0 / math.sqrt(um * um + vp * vp + w2) + 1.0 / math.sqrt(um * um + vm * vm + w2))
    return (jxx * _INV4PI, jxy * _INV4PI, jxz * _INV4PI, jyy * _INV4PI, jyz * _INV4PI,
            -(jxx + jyy) * _INV4PI)


@nb.njit(cache=True)
def lumen_half_grad_h2(dx, dy, dz, psi, theta, a, b, c):
    """(1/2) grad |h|^2 = J h (1/m, world frame) at offset p - r_m from the magnet at yaw psi, tilt theta."""
    cp = math.cos(psi)
    sp = math.sin(psi)
    u = cp * dx + sp * dy  # R_z(psi)^T (dx, dy), as to_yaw_frame
    v = cp * dy - sp * dx
    ct = math.cos(theta)
    st = math.sin(theta)
    lx = ct * u - st * dz  # R_y(theta)^T (u, v, dz)
    lz = st * u + ct * dz
    hx, hy, hz = cuboid_h_local(lx, v, lz, a, b, c)
    jxx, jxy, jxz, jyy, jyz, jzz = cuboid_jacobian_local(lx, v, lz, a, b, c)
    gx = jxx * hx + jxy * hy + jxz * hz
    gy = jxy * hx + jyy * hy + jyz * hz
    gz = jxz * hx + jyz * hy + jzz * hz
    gu = ct * gx + st * gz  # R_y(theta) g, then R_z(psi)
    return cp * gu - sp * gy, sp * gu + cp * gy, ct * gz - st * gx


@nb.njit(cache=True)
def _field_many(points, poses, zm, a, b, c, out):
    one = poses.shape[0] == 1
    for i in range(points.shape[0]):
        k = 0 if one else i
        out[i, 0], out[i, 1], out[i, 2] = lumen_h_world(points[i, 0], points[i, 1], points[i, 2], poses[k, 0],
                                                        poses[k, 1], zm, poses[k, 2], poses[k, 3], a, b, c)


@nb.njit(cache=True)
def _half_grad_many(points, poses, zm, a, b, c, out):
    one = poses.shape[0] == 1
    for i in range(points.shape[0]):
        k = 0 if one else i
        out[i, 0], out[i, 1], out[i, 2] = lumen_half_grad_h2(
            points[i, 0] - poses[k, 0], points[i, 1] - poses[k, 1], points[i, 2] - zm,
            poses[k, 2], poses[k, 3], a, b, c)


def _half_sides(params) -> tuple[float, float, float]:
    m = params.magnet
    return 0.5 * m.side_x, 0.5 * m.side_y, 0.5 * m.side_z


def check_inputs(points, pose, params, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """points as a float (n, 3) array and pose as (1, 4) or (n, 4), or a UserInputError naming the problem.

    Points inside the magnet or within ``margin`` of it are refused: the MO centre cannot be there (it is at
    least the MO's radius from the magnet's surface), and inside, the closed form is H = B/mu0 - M.
    """
    if not isinstance(params, PlantParams):
        raise UserInputError(f"params must be a PlantParams (magnav_gym.params.profile('P')), got "
                             f"{type(params).__name__}")
    try:
        pts = np.ascontiguousarray(points, dtype=np.float64)
        pos = np.ascontiguousarray(pose, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise UserInputError(f"points and pose must be numeric arrays: {exc}") from None
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise UserInputError(f"points must have shape (n, 3) (world x, y, z in metres), got {pts.shape}")
    if pos.ndim == 1:
        pos = pos[None, :]
    if pos.ndim != 2 or pos.shape[1] != 4 or pos.shape[0] not in (1, pts.shape[0]):
        raise UserInputError(f"pose must be (x_m, y_m, psi, theta) (m, m, rad, rad), shape (4,) or "
                             f"({pts.shape[0]}, 4) for one pose per point, got {np.shape(pose)}")
    if not np.isfinite(pts).all():
        raise UserInputError(f"points must be finite: row {int(np.argwhere(~np.isfinite(pts))[0, 0])} is "
                             f"{pts[np.argwhere(~np.isfinite(pts))[0, 0]].tolist()}")
    if not np.isfinite(pos).all():
        raise UserInputError(f"pose must be finite, got {pos[np.argwhere(~np.isfinite(pos))[0, 0]].tolist()}")
    local = magnet_frame(pts, pos, params.magnet_z)
    inside = np.all(np.abs(local) < np.asarray(_half_sides(params)) + margin, axis=1)
    if inside.any():
        i = int(np.argmax(inside))
        raise UserInputError(f"point {pts[i].tolist()} m lies inside the magnet at pose "
                             f"{pos[min(i, len(pos) - 1)].tolist()}"
                             + (f" (or within {margin:g} m of its surface)" if margin > 0 else "")
                             + ": the MO centre cannot be there")
    return pts, pos


def magnet_frame(points, poses, zm) -> np.ndarray:
    """R(psi, theta)^T (p - r_m): points (n, 3) in the frame of the magnet (its edges along the axes)."""
    d = points - np.stack([poses[:, 0], poses[:, 1], np.full(len(poses), zm)], axis=1)
    cp, sp = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    ct, st = np.cos(poses[:, 3]), np.sin(poses[:, 3])
    u = cp * d[:, 0] + sp * d[:, 1]
    v = cp * d[:, 1] - sp * d[:, 0]
    return np.stack([ct * u - st * d[:, 2], v, st * u + ct * d[:, 2]], axis=1)


def lumen_field_H(points, pose, params) -> np.ndarray:
    """H (A/m) at world points (n, 3) (m) of the magnet at pose (x_m, y_m, psi, theta) (m, m, rad, rad).

    ``pose`` is one pose (4,) or one per point (n, 4); ``params`` a PlantParams (magnet sides, M, z_m).
    Points inside the magnet are refused (its H there is B/mu0 - M; use ``field.field_H`` for that).
    """
    pts, pos = check_inputs(points, pose, params, 0.0)
    out = np.empty_like(pts)
    _field_many(pts, pos, params.magnet_z, *_half_sides(params), out)
    return out * params.magnet.magnetization


def lumen_force(points, pose, params) -> np.ndarray:
    """Magnetic force (N, (n, 3), world frame) on the MO centred at each world point (n, 3) (m).

    F = mu0 chi_e V (H . grad) H from the magnet at pose (x_m, y_m, psi, theta) (m, m, rad, rad), one pose
    (4,) or one per point (n, 4); ``params`` a PlantParams (``magnav_gym.params.profile("P")``). The magnet
    centre is at height ``params.magnet_z``; ``params.magnet.y_offset`` is MagNav-v0's fixed lateral offset
    and is not used here (y_m is an axis of the pose). Points inside the magnet (or within 1 um of it) are
    refused.
    """
    pts, pos = check_inputs(points, pose, params, 1e-6)
    out = np.empty_like(pts)
    _half_grad_many(pts, pos, params.magnet_z, *_half_sides(params), out)
    return out * params.force_constant
