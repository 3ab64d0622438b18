"""Forces on the MO other than contact: magnetic (paper Eq. 2), drag (Eq. 4), gravity-buoyancy (Eq. 8).

Magnetic force on a linear, isotropic, soft sphere with induced moment chi_e V H (docs/model.md §1.4):

    F_m = mu0 chi_e V (H . grad) H = (mu0 chi_e V / 2) grad |H|^2 = K * (1/2) grad |h|^2,
    K = mu0 chi_e V M^2  (``PlantParams.force_constant``),  h = H / M.

With y_0 and d fixed, F depends only on (dx, theta) (translation invariance), so the plant looks it up in a
bilinear table G(dx, theta) = (1/2) grad |h|^2 built once from the closed form (``ForceTable``); the
``exact`` force model evaluates the closed form every substep instead. The table is periodic in theta with
period pi (F is quadratic in M).
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numba as nb

_FM = {'nsz', 'arcp', 'contract', 'afn', 'reassoc'}
import numpy as np

from .field import grad_h2_world, h2_local as _h2_local

FD_STEP = 1e-5  # m, finite-difference step of grad |h|^2 (4th order: ~1e-12 relative)

DRAG_LINEAR = 0
DRAG_SCHILLER_NAUMANN = 1


@nb.njit(cache=True, fastmath=_FM)
def half_grad_h2_xz(dx, dy, dz, theta, a, b, c):
    """(1/2) d|h|^2/dx and (1/2) d|h|^2/dz (world frame, 1/m) at offset p - r_m, magnet tilted by theta.

    Directional 4th-order differences along the world x and z axes expressed in the magnet frame:
    R^T e_x = (cos, 0, sin), R^T e_z = (-sin, 0, cos). Eight field evaluations.
    """
    ct = math.cos(theta)
    st = math.sin(theta)
    lx = ct * dx - st * dz
    lz = st * dx + ct * dz
    s = FD_STEP
    gx = (8.0 * (_h2_local(lx + s * ct, dy, lz + s * st, a, b, c)
                 - _h2_local(lx - s * ct, dy, lz - s * st, a, b, c))
          - (_h2_local(lx + 2 * s * ct, dy, lz + 2 * s * st, a, b, c)
             - _h2_local(lx - 2 * s * ct, dy, lz - 2 * s * st, a, b, c))) / (12.0 * s)
    gz = (8.0 * (_h2_local(lx - s * st, dy, lz + s * ct, a, b, c)
                 - _h2_local(lx + s * st, dy, lz - s * ct, a, b, c))
          - (_h2_local(lx - 2 * s * st, dy, lz + 2 * s * ct, a, b, c)
             - _h2_local(lx + 2 * s * st, dy, lz - 2 * s * ct, a, b, c))) / (12.0 * s)
    return 0.5 * gx, 0.5 * gz


def magnetic_force(offset, theta, params) -> np.ndarray:
    """Exact magnetic force (N) on the MO at offset p - r_m (m, shape (..., 3)) from the magnet at tilt theta.

    ``params`` is a ``PlantParams``. Returns (..., 3) including F_y (the planar plant ignores F_y; it is
    identically 0 for y_0 = 0).
    """
    off = np.asarray(offset, dtype=np.float64)
    th = np.broadcast_to(np.asarray(theta, dtype=np.float64), off.shape[:-1])
    a, b, c = 0.5 * params.magnet.side_x, 0.5 * params.magnet.side_y, 0.5 * params.magnet.side_z
    flat = off.reshape(-1, 3)
    out = np.empty_like(flat)
    thf = np.ascontiguousarray(th).reshape(-1)
    for i in range(flat.shape[0]):
        g = grad_h2_world(flat[i, 0], flat[i, 1], flat[i, 2], thf[i], a, b, c, FD_STEP)
        out[i] = g
    return (0.5 * params.force_constant * out).reshape(off.shape)


# ---------------------------------------------------------------------------------------------- table
@nb.njit(cache=True, fastmath=_FM, parallel=True)
def _build_table(dxs, thetas, dy, dz, a, b, c, out):
    for j in nb.prange(thetas.shape[0]):
        for i in range(dxs.shape[0]):
            gx, gz = half_grad_h2_xz(dxs[i], dy, dz, thetas[j], a, b, c)
            out[j, i, 0] = gx
            out[j, i, 1] = gz


@dataclass(frozen=True, eq=False)
class ForceTable:
    """G(dx, theta) = (1/2) grad|h|^2 on a regular grid; F = force_constant * G. Built by ``force_table``.

    ``meta`` = (dx0, 1/ddx, n_dx, theta0, 1/dtheta, n_theta, depth, y_offset, a, b, c) is what the kernel
    needs; ``data`` has shape (n_theta, n_dx, 2) with (G_x, G_z).
    """

    data: np.ndarray
    meta: np.ndarray
    build_seconds: float

    @property
    def dx(self) -> np.ndarray:
        dx0, inv, n = self.meta[0], self.meta[1], int(self.meta[2])
        return dx0 + np.arange(n) / inv

    @property
    def theta(self) -> np.ndarray:
        t0, inv, n = self.meta[3], self.meta[4], int(self.meta[5])
        return t0 + np.arange(n) / inv

    def lookup(self, dx, theta) -> np.ndarray:
        """Bilinear G at (dx, theta) (arrays broadcast); returns (..., 2). Beyond the dx range: the
        point-dipole far field (``dipole_half_grad_h2``)."""
        dx_b, th_b = np.broadcast_arrays(np.asarray(dx, float), np.asarray(theta, float))
        out = np.empty(dx_b.shape + (2,))
        table_lookup_many(self.data, self.meta, np.ascontiguousarray(dx_b).reshape(-1),
                          np.ascontiguousarray(th_b).reshape(-1), out.reshape(-1, 2))
        return out


TABLE_FORMAT = 1  # bump when the field or force kernels change: invalidates the disk cache


def cache_dir() -> Path | None:
    """Where built tables are kept between processes: $MAGNAV_CACHE_DIR, else ~/.cache/magnav_gym;
    ``MAGNAV_CACHE_DIR=""`` disables the disk cache."""
    env = os.environ.get("MAGNAV_CACHE_DIR")
    if env == "":
        return None
    return Path(env) if env else Path.home() / ".cache" / "magnav_gym"


@functools.lru_cache(maxsize=8)
def _cached_table(a, b, c, depth, y_offset, dx_step, dx_half, th_step) -> ForceTable:
    import time

    t0 = time.perf_counter()
    n_dx = int(round(2 * dx_half / dx_step)) + 1
    n_th = int(round(math.pi / th_step)) + 1
    dxs = np.linspace(-dx_half, dx_half, n_dx)
    ths = np.linspace(-0.5 * math.pi, 0.5 * math.pi, n_th)
    meta = np.array([dxs[0], (n_dx - 1) / (dxs[-1] - dxs[0]), n_dx,
                     ths[0], (n_th - 1) / (ths[-1] - ths[0]), n_th, depth, y_offset, a, b, c])
    key = hashlib.sha256(repr((TABLE_FORMAT, a, b, c, depth, y_offset, dx_step, dx_half, th_step)).encode())
    folder = cache_dir()
    path = folder / f"force_table_{key.hexdigest()[:20]}.npy" if folder else None
    data = None
    if path is not None and path.is_file():
        try:
            data = np.load(path)
            if data.shape != (n_th, n_dx, 2) or not np.isfinite(data).all():
                data = None
        except (OSError, ValueError):
            data = None
    if data is None:
        data = np.empty((n_th, n_dx, 2))
        _build_table(dxs, ths, -y_offset, depth, a, b, c, data)
        if path is not None:
            try:  # atomic: a crash never leaves a half-written table behind
                from ..fileio import atomic_write

                atomic_write(path, lambda fh: np.save(fh, data))
            except OSError:
                pass  # read-only home: keep the table in memory only
    data.setflags(write=False)
    meta.setflags(write=False)
    return ForceTable(data=data, meta=meta, build_seconds=time.perf_counter() - t0)


def force_table(params) -> ForceTable:
    """The (cached) table for the geometry of ``params`` (magnet sides, depth d, y offset, grid)."""
    m, n = params.magnet, params.numerics
    return _cached_table(0.5 * m.side_x, 0.5 * m.side_y, 0.5 * m.side_z, m.depth, m.y_offset,
                         n.table_dx_step, n.table_dx_half_range, n.table_theta_step)


@nb.njit(cache=True, fastmath=_FM, inline="always")
def wrap_half_pi(theta):
    """theta mapped into [-pi/2, pi/2) (F has period pi in theta)."""
    return theta - math.pi * math.floor((theta + 0.5 * math.pi) / math.pi)


@nb.njit(cache=True, fastmath=_FM)
def dipole_half_grad_h2(dx, dy, dz, theta, volume):
    """(1/2) grad |h|^2 (x and z) of the magnet's point-dipole far field, h = H/M: the table's fallback
    beyond its dx range. With e = (sin, 0, cos) and q = e . r, |h|^2 = C (3 q^2 r^-8 + r^-6),
    C = (V / 4 pi)^2, so (1/2) d|h|^2/dx_i = C (3 q e_i r^-8 - 12 q^2 x_i r^-10 - 3 x_i r^-8).
    For a cube the error falls as (L/r)^4 (the quadrupole vanishes): ~1e-2 at the 60 mm table edge."""
    ex = math.sin(theta)
    ez = math.cos(theta)
    r2 = dx * dx + dy * dy + dz * dz
    q = ex * dx + ez * dz
    c = (volume / (4.0 * math.pi)) ** 2
    r8 = 1.0 / (r2 * r2 * r2 * r2)
    r10 = r8 / r2
    gx = c * (3.0 * q * ex * r8 - 12.0 * q * q * dx * r10 - 3.0 * dx * r8)
    gz = c * (3.0 * q * ez * r8 - 12.0 * q * q * dz * r10 - 3.0 * dz * r8)
    return gx, gz


@nb.njit(cache=True, fastmath=_FM, inline="always")
def table_coords(meta, dx, theta):
    """Grid coordinates (u, v) of (dx, theta) in cells (theta wrapped into the table's period)."""
    return (dx - meta[0]) * meta[1], (wrap_half_pi(theta) - meta[3]) * meta[4]


@nb.njit(cache=True, fastmath=_FM, inline="always")
def table_in_range(meta, u):
    """Whether grid coordinate u lies inside the tabulated dx range (else: the far-field fallback)."""
    return u >= 0.0 and u < meta[2] - 1.0


# a cell no grid coordinate lies in: the initial value of a kernel's cached cell
NO_CELL = (-2.0, -2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@nb.njit(cache=True, fastmath=_FM, inline="always")
def table_cell(data, meta, u, v):
    """The bilinear patch of the cell holding (u, v) (u in range): (u0, v0, then G00, dG/du, dG/dv and
    d2G/dudv of G_x, then of G_z). The MO moves ~0.1 um per substep and a cell spans 0.1 mm x 0.5 deg, so
    the kernel keeps the patch across substeps and reloads it only on leaving the cell."""
    i = int(u)
    j = min(int(v), int(meta[5]) - 2)
    a0x = data[j, i, 0]
    aux = data[j, i + 1, 0] - a0x
    avx = data[j + 1, i, 0] - a0x
    auvx = data[j + 1, i + 1, 0] - data[j + 1, i, 0] - aux
    a0z = data[j, i, 1]
    auz = data[j, i + 1, 1] - a0z
    avz = data[j + 1, i, 1] - a0z
    auvz = data[j + 1, i + 1, 1] - data[j + 1, i, 1] - auz
    return (float(i), float(j), a0x, aux, avx, auvx, a0z, auz, avz, auvz)


@nb.njit(cache=True, fastmath=_FM, inline="always")
def in_cell(cell, u, v):
    return u >= cell[0] and u < cell[0] + 1.0 and v >= cell[1] and v < cell[1] + 1.0


@nb.njit(cache=True, fastmath=_FM, inline="always")
def cell_value(cell, u, v):
    """Bilinear (G_x, G_z) at (u, v) from the patch of its cell."""
    fu = u - cell[0]
    fv = v - cell[1]
    return (cell[2] + fu * cell[3] + fv * (cell[4] + fu * cell[5]),
            cell[6] + fu * cell[7] + fv * (cell[8] + fu * cell[9]))


@nb.njit(cache=True, fastmath=_FM, inline="always")
def far_field(meta, dx, theta):
    """The fallback beyond the tabulated dx range: the point-dipole field (kept cheap on purpose: the full
    closed form there would double the cost of the lookup path)."""
    return dipole_half_grad_h2(dx, -meta[7], meta[6], theta, 8.0 * meta[8] * meta[9] * meta[10])


@nb.njit(cache=True, fastmath=_FM, inline="always")
def table_lookup(data, meta, dx, theta):
    """Bilinear (G_x, G_z) at (dx, theta); the point-dipole far field beyond the tabulated dx range."""
    u, v = table_coords(meta, dx, theta)
    if not table_in_range(meta, u):
        return far_field(meta, dx, theta)
    return cell_value(table_cell(data, meta, u, v), u, v)


@nb.njit(cache=True, fastmath=_FM)
def table_lookup_many(data, meta, dx, theta, out):
    """``table_lookup`` over arrays: out[k] = (G_x, G_z) at (dx[k], theta[k])."""
    for k in range(dx.shape[0]):
        out[k, 0], out[k, 1] = table_lookup(data, meta, dx[k], theta[k])


# ---------------------------------------------------------------------------------------------- drag
@nb.njit(cache=True, fastmath=_FM)
def drag_coefficient(speed, mu_f, wall, law, shear, n, u_ref, eps_u, rho_f, r):
    """Effective linear drag coefficient c such that F_d = -c u (kg/s), docs/model.md §1.5.

    mu_f: Stokes coefficient 6 pi mu r of the free sphere; wall: beta(delta) (beta0 in contact).
    Shear-thinning surrogate: mu_eff = mu ((|u| + eps_u)/u_ref)^(n-1). Schiller-Naumann: C_d Re/24 =
    1 + 0.15 Re^0.687 with Re = 2 rho_f r |u| / mu_eff.
    """
    c = mu_f * wall
    if shear:
        c *= ((speed + eps_u) / u_ref) ** (n - 1.0)
    if law == DRAG_SCHILLER_NAUMANN and c > 0.0:
        mu_eff = c / (wall * 6.0 * math.pi * r)
        re = 2.0 * rho_f * r * speed / mu_eff
        c *= 1.0 + 0.15 * re**0.687
    return c


@nb.njit(cache=True, fastmath=_FM, inline="always")
def wall_factor(gap, beta0, delta_min):
    """beta(delta) = 1 + (beta0 - 1) delta_min / max(delta, delta_min) (beta0 in contact)."""
    return 1.0 + (beta0 - 1.0) * delta_min / max(gap, delta_min)


def net_weight(params) -> float:
    """W = m g (1 - rho_f / rho) (N): gravity minus buoyancy, acting along -z (Eq. 8)."""
    return params.weight
