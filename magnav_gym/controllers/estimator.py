"""Smoothed differentiation of the camera pose and model-based force inference (docs/model.md §5.1, E2-E5).

E2: a causal Savitzky-Golay fit (window 9, quadratic) evaluated at the newest sample gives position,
velocity and acceleration; the weights are ``scipy.signal.savgol_coeffs`` (they equal docs/model.md's printed
ones). Until 9 frames exist the fit uses the frames it has (2-point difference, then zero acceleration).

E4-E5: the direct magnetic model at the estimated pose, from the plant's own force table:
F'_m = K G(x^ - x_m, theta_m), N' = W - F'_mz (vertical balance on the wall, z'' = 0).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import savgol_coeffs

from ..physics.forces import table_lookup_many

WINDOW = 9


def sg_weights(period: float, window: int = WINDOW, order: int = 2) -> np.ndarray:
    """(3, window) causal weights, oldest -> newest, for value, first and second derivative."""
    return np.stack([savgol_coeffs(window, order, deriv=d, delta=period, pos=window - 1, use="dot")
                     for d in range(3)])


class SavitzkyGolay:
    """Batched causal SG differentiator over a ring of the last ``WINDOW`` samples per env.

    The buffer and sample count live in arrays the caller owns (the policy ``state``), so the filter
    itself is stateless: ``update(buf, count, new) -> (value, rate, accel)``.
    """

    def __init__(self, period: float):
        self.period = period
        self.w = sg_weights(period)

    def update(self, buf: np.ndarray, count: np.ndarray, new: np.ndarray):
        """Shift ``new`` (N,) into ``buf`` (N, WINDOW) in place; returns value, rate, acceleration (N,)."""
        buf[:, :-1] = buf[:, 1:]
        buf[:, -1] = new
        count += 1
        full = count >= WINDOW
        val = np.where(full, buf @ self.w[0], new)
        rate = np.where(full, buf @ self.w[1],
                        np.where(count >= 2, (buf[:, -1] - buf[:, -2]) / self.period, 0.0))
        acc = np.where(full, buf @ self.w[2], 0.0)
        return val, rate, acc


def magnetic_force_estimate(table, force_constant: float, dx: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(N, 2) F'_m = (F_x, F_z) at offsets dx and tilts theta from the plant's table (E4)."""
    out = np.empty((len(dx), 2))
    table_lookup_many(table.data, table.meta, np.ascontiguousarray(dx, dtype=float),
                      np.ascontiguousarray(theta, dtype=float), out)
    return out * force_constant
