"""The inverse magnetic problem: which magnet offset dx = x - x_m and tilt theta give a wanted force
(docs/model.md §3.4, §5.3, §5.4).

Everything is read off the plant's own force table (``physics.forces.force_table``), so the controllers'
model is the plant's code, not a copy. ``ForceMap`` holds F_x, N = W - F_z and the local-stability mask
dF_x/d(dx) < 0 on the table grid.

* Mode 2 needs the usable branch B(theta): the contiguous stable dx interval around the F_x zero crossing
  nearest dx = 0, on which Phi(dx) = F_x(dx, theta) is monotone and can be inverted by interpolation.
* Mode 3 solves, per env and frame,

      min J = ((F_x - F_cmd)/F_s)^2 + w_N (max(0, N - N*)/N_s)^2 + w_th ((th - th_prev)/dth_s)^2
              + w_x ((dx - dx_prev)/dx_s)^2
      s.t. dF_x/d(dx) < 0, N <= N_max, |th| <= 90 deg, |x_m' - x_m| <= v_max T, |th - th_m| <= w_max T.

  The rate limits bound the feasible set to a window around the current magnet pose, so the solver
  searches only that window, coarse (4 x 4 table cells) then fine (one cell) around the coarse optimum:
  a few hundred table reads per env and frame instead of docs/model.md's 73 000-point exhaustive search.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


class ForceMap:
    """F_x, N and stability on the force-table grid, scaled to newtons for the nominal plant."""

    def __init__(self, table, force_constant: float, weight: float):
        self.dx = table.dx
        self.theta = table.theta
        self.fx = np.ascontiguousarray(table.data[:, :, 0] * force_constant)
        self.normal = np.ascontiguousarray(weight - table.data[:, :, 1] * force_constant)
        dfx = np.gradient(self.fx, self.dx, axis=1)
        self.stable = np.ascontiguousarray(dfx < 0)
        self.meta = np.array([self.dx[0], 1.0 / (self.dx[1] - self.dx[0]), len(self.dx),
                              self.theta[0], 1.0 / (self.theta[1] - self.theta[0]), len(self.theta)])

    def row(self, theta: float) -> int:
        return int(np.argmin(np.abs(self.theta - theta)))

    def usable_branch(self, theta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(dx, F_x, N) on B(theta), dx increasing (F_x decreasing)."""
        j = self.row(theta)
        fx, st = self.fx[j], self.stable[j]
        sign_change = np.flatnonzero((np.sign(fx[:-1]) != np.sign(fx[1:])) & st[:-1])
        if len(sign_change) == 0:
            raise ValueError(f"no stable zero crossing of F_x at theta = {math.degrees(theta):.1f} deg")
        k0 = sign_change[np.argmin(np.abs(self.dx[sign_change]))]
        lo = k0
        while lo > 0 and st[lo - 1]:
            lo -= 1
        hi = k0
        while hi < len(st) - 1 and st[hi + 1]:
            hi += 1
        return self.dx[lo:hi + 1], fx[lo:hi + 1], self.normal[j, lo:hi + 1]

    def fixed_tilt_for_load(self, n_target: float, theta_min: float = 0.0,
                            theta_max: float = math.pi / 2 - 1e-9) -> float:
        """theta_2 = argmin_theta |max_{B(theta)} N - N_target| (mode 2's fixed-angle scaling, §5.3)."""
        best, best_err = None, np.inf
        for th in self.theta[(self.theta >= theta_min) & (self.theta <= theta_max)]:
            try:
                _, _, n = self.usable_branch(th)
            except ValueError:
                continue
            err = abs(n.max() - n_target)
            if err < best_err:
                best, best_err = th, err
        if best is None:
            raise ValueError("no tilt has a usable branch")
        return float(best)

    def lowest_load_pose(self, f_x: float, n_star: float, w_n: float, f_s: float, n_s: float):
        """Global minimiser (theta, dx) of the mode-3 cost without smoothness terms: the start-up pose."""
        j = ((self.fx - f_x) / f_s) ** 2 + w_n * (np.maximum(0.0, self.normal - n_star) / n_s) ** 2
        j = np.where(self.stable, j, np.inf)
        jt, jx = np.unravel_index(np.argmin(j), j.shape)
        return float(self.theta[jt]), float(self.dx[jx])


@nb.njit(cache=True, inline="always")
def _cost(fx, nn, f_cmd, n_star, th, dx, th_prev, dx_prev, w):
    excess = nn - n_star
    if excess < 0.0:
        excess = 0.0
    a = (fx - f_cmd) / w[0]
    b = excess / w[1]
    c = (th - th_prev) / w[2]
    d = (dx - dx_prev) / w[3]
    return a * a + w[4] * b * b + w[5] * c * c + w[6] * d * d


@nb.njit(cache=True)
def solve_window(fxg, ng, stable, meta, x_hat, x_m, th_m, f_cmd, n_star, n_max, th_prev, dx_prev,
                 x_rate, th_rate, w, out):
    """Mode-3 inverse problem for every env k; writes out[k] = (dx, theta, F_x, N, feasible).

    w = (F_s, N_s, dth_s, dx_s, w_N, w_th, w_x). Candidates outside the rate window, unstable or with
    N > n_max are excluded; if none is left the least-N stable candidate of the window is taken.
    """
    dx0, inv_dx, n_dx, th0, inv_th, n_th = meta[0], meta[1], int(meta[2]), meta[3], meta[4], int(meta[5])
    for k in range(x_hat.shape[0]):
        dx_lo = x_hat[k] - x_m[k] - x_rate
        dx_hi = x_hat[k] - x_m[k] + x_rate
        i_lo = max(0, int(math.ceil((dx_lo - dx0) * inv_dx)))
        i_hi = min(n_dx - 1, int(math.floor((dx_hi - dx0) * inv_dx)))
        t_lo = max(th_m[k] - th_rate, -0.5 * math.pi)
        t_hi = min(th_m[k] + th_rate, 0.5 * math.pi)
        j_lo = max(0, int(math.ceil((t_lo - th0) * inv_th)))
        j_hi = min(n_th - 1, int(math.floor((t_hi - th0) * inv_th)))
        best = np.inf
        bi = -1
        bj = -1
        fb_n = np.inf
        fi = -1
        fj = -1
        for stage in range(2):
            if stage == 0:
                a_lo, a_hi, b_lo, b_hi, step = j_lo, j_hi, i_lo, i_hi, 4
            else:
                if bi < 0:
                    break
                a_lo, a_hi = max(j_lo, bj - 4), min(j_hi, bj + 4)
                b_lo, b_hi = max(i_lo, bi - 4), min(i_hi, bi + 4)
                step = 1
            for j in range(a_lo, a_hi + 1, step):
                th = th0 + j / inv_th
                for i in range(b_lo, b_hi + 1, step):
                    if not stable[j, i]:
                        continue
                    nn = ng[j, i]
                    if nn > n_max:
                        if nn < fb_n:
                            fb_n, fi, fj = nn, i, j
                        continue
                    dx = dx0 + i / inv_dx
                    c = _cost(fxg[j, i], nn, f_cmd[k], n_star[k], th, dx, th_prev[k], dx_prev[k], w)
                    if c < best:
                        best, bi, bj = c, i, j
        feasible = 1.0
        if bi < 0:
            feasible = 0.0
            if fi < 0:  # nothing stable in reach: hold the current pose
                out[k, 0] = x_hat[k] - x_m[k]
                out[k, 1] = th_m[k]
                out[k, 2] = np.nan
                out[k, 3] = np.nan
                out[k, 4] = -1.0
                continue
            bi, bj = fi, fj
        out[k, 0] = dx0 + bi / inv_dx
        out[k, 1] = th0 + bj / inv_th
        out[k, 2] = fxg[bj, bi]
        out[k, 3] = ng[bj, bi]
        out[k, 4] = feasible
