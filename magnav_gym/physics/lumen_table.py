"""Force table of MagNav-Lumen: the magnetic force on the MO on the floor over its offset in the magnet's yaw
frame and the tilt (docs/model.md §7.4).

With the MO on the floor the offset from the magnet centre is (u, v, d) in the yaw frame (u along the tilt
plane, v across it; d = ``MagnetParams.depth``), and F = K R_z(psi) G(u, v, theta) with
G = (1/2) grad |h|^2 = ``lumen_field.lumen_half_grad_h2`` at psi = 0. G is stored on a regular grid over the
fundamental domain of its symmetries (each exact, tests/test_lumen_field.py):

    period pi in theta (F is quadratic in M)
    mirror through the tilt plane:  G(u, -v, t) = (G_u, -G_v, G_z)(u, v, t)
    mirror across it with the tilt:  G(-u, v, -t) = (-G_u, G_v, G_z)(u, v, t)

i.e. u in [-R, R], v in [0, R], theta in [0, pi/2], and interpolated trilinearly. Offsets with |u| or |v| >= R
get the exact force (``lumen_half_grad_h2``: exact, and only where the MO is far from the magnet). Values are
stored as float32 (relative rounding 6e-8, far below the interpolation error); the defaults (R = 30 mm,
0.25 mm, 1 deg) take 32 MB and interpolate to <= 4.6e-4 of the 2.5 uN full scale (docs/model.md §7.4).
"""

from __future__ import annotations

import functools
import hashlib
import math
import time
from dataclasses import dataclass

import numba as nb
import numpy as np

from ..params import PlantParams, UserInputError
from .forces import cache_dir, wrap_half_pi
from .lumen_field import check_inputs, lumen_half_grad_h2

TABLE_FORMAT = 1  # bump when the field or force kernels change: invalidates the disk cache
HALF_RANGE = 0.03  # m, R
STEP = 2.5e-4  # m, along and across
THETA_STEP = math.radians(1.0)  # rad
MAX_BYTES = 4e8

# meta = (R, 1/step, n_u, n_v, 1/theta_step, n_t, depth, a, b, c)


@nb.njit(cache=True, parallel=True)
def _build(meta, out):
    r, inv_s, n_u, n_v, inv_t, n_t = meta[0], meta[1], int(meta[2]), int(meta[3]), meta[4], int(meta[5])
    for lj in nb.prange(n_t * n_v):
        l = lj // n_v
        j = lj % n_v
        for i in range(n_u):
            g = lumen_half_grad_h2(-r + i / inv_s, j / inv_s, meta[6], 0.0, l / inv_t, meta[7], meta[8], meta[9])
            out[l, j, i, 0] = g[0]
            out[l, j, i, 1] = g[1]
            out[l, j, i, 2] = g[2]


@nb.njit(cache=True, inline="always")
def lumen_table_coords(meta, u, v, theta):
    """Grid coordinates (fu, fv, ft) in cells of the yaw-frame offset (u, v) and tilt theta, mapped into
    the stored domain, with the signs (s_u, s_v) that map G back, and whether (u, v) lies in the table."""
    r = meta[0]
    inside = abs(u) < r and abs(v) < r
    t = wrap_half_pi(theta)
    su = 1.0
    sv = 1.0
    if t < 0.0:
        t = -t
        u = -u
        su = -1.0
    if v < 0.0:
        v = -v
        sv = -1.0
    return (u + r) * meta[1], v * meta[1], t * meta[4], su, sv, inside


# a cell no grid coordinate lies in: the initial value of a kernel's cached cell
LUMEN_NO_CELL = (-2.0,) * 3 + (0.0,) * 24


@nb.njit(cache=True, inline="always")
def _patch(data, i, j, l, k):
    """Coefficients of 1, a, b, c, ab, ac, bc, abc of the trilinear patch of component k in cell (i, j, l)."""
    f000 = np.float64(data[l, j, i, k])
    f100 = np.float64(data[l, j, i + 1, k])
    f010 = np.float64(data[l, j + 1, i, k])
    f001 = np.float64(data[l + 1, j, i, k])
    f110 = np.float64(data[l, j + 1, i + 1, k])
    f101 = np.float64(data[l + 1, j, i + 1, k])
    f011 = np.float64(data[l + 1, j + 1, i, k])
    f111 = np.float64(data[l + 1, j + 1, i + 1, k])
    return (f000, f100 - f000, f010 - f000, f001 - f000, f110 - f100 - f010 + f000, f101 - f100 - f001 + f000,
            f011 - f010 - f001 + f000, f111 - f110 - f101 - f011 + f100 + f010 + f001 - f000)


@nb.njit(cache=True, inline="always")
def lumen_table_cell(data, meta, fu, fv, ft):
    """The trilinear patch of the cell holding grid coordinates (fu, fv, ft) (in the table): its origin
    (i, j, l), then per component of G the coefficients of 1, a, b, c, ab, ac, bc, abc in the fractions
    (a, b, c) = (fu - i, fv - j, ft - l). As MagNav-v0's plant does with its 1-D cell, a kernel can keep it
    while the MO and the magnet stay in the cell (``lumen_in_cell``) and evaluate it (``lumen_cell_value``)."""
    i = min(int(fu), int(meta[2]) - 2)
    j = min(int(fv), int(meta[3]) - 2)
    l = min(int(ft), int(meta[5]) - 2)
    return ((float(i), float(j), float(l)) + _patch(data, i, j, l, 0) + _patch(data, i, j, l, 1)
            + _patch(data, i, j, l, 2))


@nb.njit(cache=True, inline="always")
def lumen_in_cell(cell, fu, fv, ft):
    return (fu >= cell[0] and fu <= cell[0] + 1.0 and fv >= cell[1] and fv <= cell[1] + 1.0
            and ft >= cell[2] and ft <= cell[2] + 1.0)


@nb.njit(cache=True, inline="always")
def _patch_value(cell, o, a, b, c):
    return (cell[o] + a * (cell[o + 1] + b * cell[o + 4]) + b * cell[o + 2]
            + c * (cell[o + 3] + a * cell[o + 5] + b * (cell[o + 6] + a * cell[o + 7])))


@nb.njit(cache=True, inline="always")
def lumen_cell_value(cell, fu, fv, ft, su, sv):
    """G (yaw frame) at grid coordinates (fu, fv, ft) from the patch of their cell, signs restored."""
    a = fu - cell[0]
    b = fv - cell[1]
    c = ft - cell[2]
    return (su * _patch_value(cell, 3, a, b, c), sv * _patch_value(cell, 11, a, b, c),
            _patch_value(cell, 19, a, b, c))


@nb.njit(cache=True, inline="always")
def lumen_table_lookup_cached(data, meta, cell, u, v, theta):
    """G (1/m, yaw frame) at yaw-frame offset (u, v) of the MO on the floor and tilt theta, and the cell:
    trilinear on the table from ``cell`` if (u, v, theta) is still in it, else from the cell reloaded (start
    with ``LUMEN_NO_CELL``); the exact closed form beyond the table (|u| or |v| >= R)."""
    fu, fv, ft, su, sv, inside = lumen_table_coords(meta, u, v, theta)
    if not inside:
        gu, gv, gz = lumen_half_grad_h2(u, v, meta[6], 0.0, theta, meta[7], meta[8], meta[9])
        return gu, gv, gz, cell
    if not lumen_in_cell(cell, fu, fv, ft):
        cell = lumen_table_cell(data, meta, fu, fv, ft)
    gu, gv, gz = lumen_cell_value(cell, fu, fv, ft, su, sv)
    return gu, gv, gz, cell


@nb.njit(cache=True)
def lumen_table_lookup(data, meta, u, v, theta):
    """``lumen_table_lookup_cached`` without a kept cell: G (1/m, yaw frame)."""
    g = lumen_table_lookup_cached(data, meta, LUMEN_NO_CELL, u, v, theta)
    return g[0], g[1], g[2]


@nb.njit(cache=True, inline="always")
def lumen_table_world_cached(data, meta, cell, dx, dy, psi, theta):
    """World-frame G at horizontal offset (dx, dy) = MO - magnet centre, magnet yaw psi and tilt theta, and
    the kept cell (``lumen_table_lookup_cached``): what a plant substep calls."""
    cp = math.cos(psi)
    sp = math.sin(psi)
    gu, gv, gz, cell = lumen_table_lookup_cached(data, meta, cell, cp * dx + sp * dy, cp * dy - sp * dx, theta)
    return cp * gu - sp * gv, sp * gu + cp * gv, gz, cell


@nb.njit(cache=True)
def lumen_table_world(data, meta, dx, dy, psi, theta):
    """``lumen_table_world_cached`` without a kept cell."""
    g = lumen_table_world_cached(data, meta, LUMEN_NO_CELL, dx, dy, psi, theta)
    return g[0], g[1], g[2]


@nb.njit(cache=True)
def _lookup_many(data, meta, u, v, theta, out):
    for k in range(u.shape[0]):
        out[k, 0], out[k, 1], out[k, 2] = lumen_table_lookup(data, meta, u[k], v[k], theta[k])


@nb.njit(cache=True)
def _world_many(data, meta, points, poses, out):
    """World-frame G at each point, keeping the cell from one point to the next (a trajectory reloads it
    only on leaving it); returns the number of cell loads."""
    one = poses.shape[0] == 1
    cell = LUMEN_NO_CELL
    loads = 0
    for i in range(points.shape[0]):
        k = 0 if one else i
        out[i, 0], out[i, 1], out[i, 2], new = lumen_table_world_cached(
            data, meta, cell, points[i, 0] - poses[k, 0], points[i, 1] - poses[k, 1], poses[k, 2], poses[k, 3])
        loads += new[0] != cell[0] or new[1] != cell[1] or new[2] != cell[2]
        cell = new
    return loads


@dataclass(frozen=True, eq=False)
class LumenForceTable:
    """G(u, v, theta) on the fundamental domain (module docstring); built by ``lumen_force_table``.

    ``data`` has shape (n_theta, n_v, n_u, 3) (float32, G_u, G_v, G_z in 1/m); ``meta`` is what the kernels
    need; ``params`` the PlantParams it was built for (its force_constant and floor height).
    """

    data: np.ndarray
    meta: np.ndarray
    params: object
    build_seconds: float

    @property
    def half_range(self) -> float:
        return float(self.meta[0])

    @property
    def step(self) -> float:
        return 1.0 / float(self.meta[1])

    @property
    def theta_step(self) -> float:
        return 1.0 / float(self.meta[4])

    def lookup(self, along, across, theta) -> np.ndarray:
        """G (1/m, yaw frame, (..., 3)) at yaw-frame offsets (along, across) (m) and tilts theta (rad)."""
        u, v, t = (np.ascontiguousarray(x, dtype=np.float64) for x in np.broadcast_arrays(along, across, theta))
        out = np.empty(u.shape + (3,))
        _lookup_many(self.data, self.meta, u.reshape(-1), v.reshape(-1), t.reshape(-1), out.reshape(-1, 3))
        return out

    def force(self, xy, pose) -> np.ndarray:
        """Magnetic force (N, world frame, (n, 3)) on the MO on the floor at world (x, y) (m, (n, 2)) from the
        magnet at pose (x_m, y_m, psi, theta), one (4,) or one per point (n, 4): ``lumen_force`` through
        the table. Consecutive points share the table cell while they stay in it (as along a trajectory)."""
        xy = np.asarray(xy)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise UserInputError(f"xy must have shape (n, 2) (the MO's world x, y on the floor, m), got "
                                 f"{np.shape(xy)}")
        p = self.params
        z = p.contact.wall_z + p.mo.radius
        pts, pos = check_inputs(np.column_stack([xy, np.full(len(xy), z)]), pose, p, 1e-6)
        out = np.empty_like(pts)
        _world_many(self.data, self.meta, pts, pos, out)
        return out * p.force_constant


def _grid(half_range: float, step: float, theta_step: float) -> tuple[int, int, int]:
    for name, v in (("half_range", half_range), ("step", step), ("theta_step", theta_step)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise UserInputError(f"lumen force table: {name} = {v!r} must be a finite number > 0")
    n_s = max(1, round(half_range / step))
    n_t = max(1, round(0.5 * math.pi / theta_step))
    size = (2 * n_s + 1) * (n_s + 1) * (n_t + 1) * 3 * 4
    if size > MAX_BYTES:
        raise UserInputError(f"lumen force table of {size / 1e6:.0f} MB (half_range {half_range} m, step {step} m, "
                             f"theta_step {theta_step} rad): at most {MAX_BYTES / 1e6:.0f} MB; use coarser steps")
    return n_s, n_t, size


def cached_array(path, shape, dtype, build):
    """The array at ``path`` (.npy) if it is there with this shape and dtype and finite, else ``build()``,
    saved there atomically (a crash never leaves a half-written file; a read-only cache keeps it in memory).
    ``path`` None: no disk cache."""
    if path is not None and path.is_file():
        try:
            data = np.load(path)
            if data.shape == shape and data.dtype == dtype and np.isfinite(data).all():
                return data
        except (OSError, ValueError):
            pass
    data = build()
    if path is not None:
        try:
            from ..fileio import atomic_write

            atomic_write(path, lambda fh: np.save(fh, data))
        except OSError:
            pass
    return data


def _built(meta, shape):
    full = np.empty(shape)
    _build(meta, full)
    return full.astype(np.float32)


@functools.lru_cache(maxsize=4)
def _cached(a, b, c, depth, half_range, n_s, n_t):
    t0 = time.perf_counter()
    meta = np.array([half_range, n_s / half_range, 2 * n_s + 1, n_s + 1, n_t / (0.5 * math.pi), n_t + 1,
                     depth, a, b, c])
    shape = (n_t + 1, n_s + 1, 2 * n_s + 1, 3)
    key = hashlib.sha256(repr((TABLE_FORMAT, a, b, c, depth, half_range, n_s, n_t)).encode()).hexdigest()[:20]
    folder = cache_dir()
    data = cached_array(folder / f"lumen_force_table_{key}.npy" if folder else None, shape, np.float32,
                        lambda: _built(meta, shape))
    data.setflags(write=False)
    meta.setflags(write=False)
    return data, meta, time.perf_counter() - t0


def lumen_force_table(params, half_range: float = HALF_RANGE, step: float = STEP,
                      theta_step: float = THETA_STEP) -> LumenForceTable:
    """The (cached in memory and on disk, ``forces.cache_dir``) table for the geometry of ``params``.

    half_range R (m): the table covers |u|, |v| < R (the exact force beyond); step (m) along and across and
    theta_step (rad) are rounded so that R / step and (pi/2) / theta_step are whole numbers.
    """
    if not isinstance(params, PlantParams):
        raise UserInputError(f"params must be a PlantParams (magnav_gym.params.profile('P')), got "
                             f"{type(params).__name__}")
    n_s, n_t, _ = _grid(half_range, step, theta_step)
    m = params.magnet
    data, meta, seconds = _cached(0.5 * m.side_x, 0.5 * m.side_y, 0.5 * m.side_z, m.depth, float(half_range),
                                  n_s, n_t)
    return LumenForceTable(data=data, meta=meta, params=params, build_seconds=seconds)
