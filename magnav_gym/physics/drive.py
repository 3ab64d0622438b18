"""The two magnet drives (paper Eq. 10) under their position controllers, and the first-order-lag
alternative (docs/model.md §1.12, C18).

DC motor with inductance, per axis (motor-side angle w, output position q = ratio * w):

    L di/dt  = u - R i - k_e w',      J w'' = eta k_m i - b w',      u = sat(K_p (q_ref - q) - K_d q', +-U_max)

Linear axis: ratio = rho_x (m/rad); the magnetic reaction on the carriage (~uN) is neglected. Rotary axis:
ratio = 1 / i_theta. Update per substep: the current implicit in R (stable for any h, tau_e = 5.7 ms), then
the speed implicit in b, then the position with the new speed (semi-implicit Euler). The motor alone is
lightly damped (omega_n ~ 430 rad/s): docs/model.md §1.15 asks for 1e-4 s substeps; with this update the metrics
are converged at the default 2e-4 s (tests/test_metrics.py).

Lag model: q' = (q_ref - q) / tau with tau = -dt_c / ln(1 - couple_c) (28 ms for couple_c = 0.3 per 10 ms),
integrated exactly over the substep.
"""

from __future__ import annotations

import math

import numba as nb

_FM = {'nsz', 'arcp', 'contract', 'afn', 'reassoc'}


@nb.njit(cache=True, fastmath=_FM, inline="always")
def position_controller(q_ref, q, qd, kp, kd, u_max):
    """u = sat(K_p (q_ref - q) - K_d q', +-U_max) (V): the drive controllers R_xm, R_phim."""
    u = kp * (q_ref - q) - kd * qd
    if u > u_max:
        return u_max
    if u < -u_max:
        return -u_max
    return u


@nb.njit(cache=True, fastmath=_FM)
def dc_motor_coefficients(h, inductance, resistance, k_e, k_m, eta, inertia, b, ratio):
    """The substep-invariant coefficients of ``dc_motor_advance`` (computed once per frame)."""
    return (h / inductance, 1.0 / (1.0 + h * resistance / inductance), k_e / ratio,
            h / inertia * eta * k_m, 1.0 / (1.0 + h * b / inertia), ratio)


@nb.njit(cache=True, fastmath=_FM)
def dc_motor_advance(q, qd, i, u, h, c):
    """One substep with precomputed coefficients ``c`` (see ``dc_motor_step``). Returns (q, q', i)."""
    i_new = (i + c[0] * (u - c[2] * qd)) * c[1]
    qd_new = (qd + c[3] * c[5] * i_new) * c[4]
    return q + h * qd_new, qd_new, i_new


@nb.njit(cache=True, fastmath=_FM)
def dc_motor_step(q, qd, i, u, h, inductance, resistance, k_e, k_m, eta, inertia, b, ratio):
    """One substep of a DC motor driven by voltage u. Returns (q, q', i).

    i+ = (i + h/L (u - k_e w)) / (1 + h R/L);  w+ = (w + h/J eta k_m i+) / (1 + h b/J);  q+ = q + h ratio w+.
    """
    c = dc_motor_coefficients(h, inductance, resistance, k_e, k_m, eta, inertia, b, ratio)
    return dc_motor_advance(q, qd, i, u, h, c)


@nb.njit(cache=True, fastmath=_FM)
def lag_step(q, q_ref, h, tau):
    """Exact first-order lag over h. Returns (q, q', 0)."""
    err = (q - q_ref) * math.exp(-h / tau)
    q_new = q_ref + err
    return q_new, (q_new - q) / h, 0.0


def motor_steady_speed(u: float, resistance: float, k_e: float, k_m: float, eta: float, b: float) -> float:
    """Steady motor speed (rad/s) at constant voltage u: w = eta k_m u / (R b + eta k_m k_e)."""
    return eta * k_m * u / (resistance * b + eta * k_m * k_e)
