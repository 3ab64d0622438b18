"""Wall contact: normal reaction, dry friction, rolling resistance and the regime logic (docs/model.md §1.6-1.8,
§1.11).

Sign conventions (docs/model.md §1.2): F_fr is the tangential force of the wall on the MO (+x); its moment about
the centre is -r F_fr. Rolling without slip is v_s = x' - r phi' = 0. The translational resultant without
dry friction is F_a = F_mx + F_dx; the viscous torque T_a = T_d.

Regimes: one enumeration, the paper's four (``REGIME_NAMES``), stored in the state and reported in the
diagnostics and ``info["regime"]`` alike: REST (x' = phi' = 0), SLIDE (v_s != 0, phi' = 0: sliding without
rolling), ROLL (v_s = 0), ROLL_SLIP (v_s != 0, phi' != 0). The step logic has three branches, rest, roll
and slip (SLIDE or ROLL_SLIP, which one decided by phi' at the end of the step).

With Profile P, k_r / r = 0.11-0.21 < k_frS = 0.25: the MO breaks away by rolling and essentially never
slides (docs/model.md §1.8). The slip branch is exercised by parameter sets with k_r / r > k_frS (tests do this).
"""

from __future__ import annotations

import numba as nb

_FM = {'nsz', 'arcp', 'contract', 'afn', 'reassoc'}

# the paper's four regimes (state, diagnostics and info["regime"])
REGIME_NAMES = ("rest", "slide", "roll", "roll_slip")
REST, SLIDE, ROLL, ROLL_SLIP = range(4)  # (1) stationary, (2) sliding without rolling, (3) pure rolling,
#                                          (4) rolling with slip


@nb.njit(cache=True, fastmath=_FM, inline="always")
def _sgn(v):
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


@nb.njit(cache=True, fastmath=_FM, inline="always")
def normal_constraint(f_mz, weight, f_dz):
    """N = max(0, W - F_mz - F_dz): vertical balance with z'' = 0 on the wall (constraint contact)."""
    n = weight - f_mz - f_dz
    return n if n > 0.0 else 0.0


@nb.njit(cache=True, fastmath=_FM)
def kelvin_voigt_step(z, zd, f_ext, m, k_c, c_c, wall_top, h):
    """One backward-Euler step of the wall-normal motion with the Kelvin-Voigt wall (paper Eq. 9).

    f_ext: every vertical force but the contact (F_mz + F_dz - W). wall_top = z_w + r. Returns
    (z, z', N). The contact frequency sqrt(k_c/m) ~ 5e4 rad/s makes explicit schemes need h < 2e-6 s;
    the implicit update is unconditionally stable and tends to the constraint model.
    """
    p = wall_top - z
    zd_new = (m * zd + h * (f_ext + k_c * p)) / (m + h * c_c + h * h * k_c)
    p_new = p - h * zd_new
    n = k_c * p_new - c_c * zd_new
    if p_new <= 0.0 or n <= 0.0:
        zd_new = zd + h * f_ext / m
        n = 0.0
    if abs(zd_new) < 1e-280:  # at rest z' decays ~100x per substep: flush it before it turns subnormal
        zd_new = 0.0
    return z + h * zd_new, zd_new, n


@nb.njit(cache=True, fastmath=_FM, inline="always")
def kinetic_friction(v, n, k_d, b1n, b3n):
    """F_kin(v) = F0 - b1 v + b3 v^3 with F0 = k_frD N, b1 = b1n N, b3 = b3n N (v >= 0), docs/model.md §1.6."""
    return n * (k_d - b1n * v + b3n * v * v * v)


@nb.njit(cache=True, fastmath=_FM, inline="always")
def mo_tangential_step(x, xd, phi, phid, regime, f_a, t_a, n, m, inertia, r, k_s, k_d, b1n, b3n,
                       k_r0, gamma, h):
    """Advance (x, x', phi, phi', regime) by one semi-implicit Euler step of length h.

    f_a: F_mx + F_dx (N); t_a: viscous torque T_d (N m); n: normal reaction (N).
    Returns (x, x', phi, phi', regime, F_fr).
    """
    m_roll = n * (k_r0 + gamma * n)  # rolling-resistance moment magnitude k_r N
    if regime == REST:
        if abs(f_a) <= k_s * n and abs(r * f_a + t_a) <= m_roll:
            return x, 0.0, phi, 0.0, REST, -f_a
        # break-away: by rolling if its threshold k_r N / r is the lower one (docs/model.md §1.8)
        if m_roll / r <= k_s * n:
            regime = ROLL
        else:
            regime = SLIDE  # the slip branch below
    slip_dir = 0.0
    if regime == ROLL:
        sigma = _sgn(xd)
        if sigma == 0.0:
            sigma = _sgn(f_a + t_a / r)
        xdd = (f_a + t_a / r - sigma * m_roll / r) / (m + inertia / (r * r))
        f_fr = m * xdd - f_a  # friction needed to keep v_s = 0
        if abs(f_fr) <= k_s * n:
            xd_new = xd + h * xdd
            if xd_new * sigma <= 0.0:  # would reverse within the step: static again
                return x, 0.0, phi, 0.0, REST, f_fr
            return x + h * xd_new, xd_new, phi + h * xd_new / r, xd_new / r, ROLL, f_fr
        regime = SLIDE  # the slip branch below
        slip_dir = -_sgn(f_fr)  # the contact point slides against the saturated friction
    # slip (SLIDE or ROLL_SLIP): kinetic friction opposes the slip velocity
    vs = xd - r * phid
    if slip_dir == 0.0:  # not just broken out of ROLL (there vs is only round-off)
        slip_dir = _sgn(vs) if vs != 0.0 else _sgn(f_a)
    f_fr = -slip_dir * kinetic_friction(abs(vs), n, k_d, b1n, b3n)
    xd_new = xd + h * (f_a + f_fr) / m
    drive = -r * f_fr + t_a
    if phid == 0.0 and abs(drive) <= m_roll:
        phid_new = 0.0  # regime 2: sliding without rolling
    else:
        s_phi = _sgn(phid)
        if s_phi == 0.0:
            s_phi = _sgn(drive)
        phid_new = phid + h * (drive - s_phi * m_roll) / inertia
        if phid != 0.0 and phid_new * s_phi < 0.0:
            phid_new = 0.0
    vs_new = xd_new - r * phid_new
    if vs_new * slip_dir <= 0.0:
        # slip reverses within the step: lock into rolling, conserving angular momentum about the contact
        xd_new = (m * xd_new + inertia * phid_new / r) / (m + inertia / (r * r))
        phid_new = xd_new / r
        if xd_new == 0.0:
            return x, 0.0, phi, 0.0, REST, f_fr
        return x + h * xd_new, xd_new, phi + h * phid_new, phid_new, ROLL, f_fr
    return x + h * xd_new, xd_new, phi + h * phid_new, phid_new, SLIDE if phid_new == 0.0 else ROLL_SLIP, f_fr


def rolling_threshold(n: float, params) -> float:
    """Axial force k_r N / r (N) above which a resting MO starts to roll (T_a = 0)."""
    c = params.contact
    return (c.rolling_k0 + c.rolling_gamma * n) * n / params.mo.radius


def sliding_threshold(n: float, params) -> float:
    """Axial force k_frS N (N) above which static friction cannot hold the contact point."""
    return params.contact.static_friction * n

