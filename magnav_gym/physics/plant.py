"""The plant step: the one entry point every env, controller model and Monte Carlo runner calls.

One call advances a batch of N plants by one control period (one camera frame) in ``substeps`` substeps of
length h, in the order of docs/model.md §5.5 (the free-body diagram read top to bottom):

    drives (Eq. 10) -> magnet pose -> magnetic force (Eq. 2) -> drag (Eq. 4) -> normal reaction (Eq. 9 /
    constraint) -> friction and regime (Eqs. 5, 6) -> integrator,

and accumulates the metric integrals (tracking error against the reference, normal load) over the substeps,
so metrics do not depend on the control rate.

Arrays (float64, batch first):

* ``state``   (N, len(STATE_FIELDS))  -- see ``STATE_FIELDS``; ``regime`` is a ``contact.REGIME_NAMES`` index as a float.
* ``command`` (N, 2)                  -- drive setpoints (x_m_ref [m], theta_ref [rad]), held over the frame.
* ``packed``  (N, len(PARAM_FIELDS))  -- ``pack_params`` of one ``PlantParams`` per plant (a batch of
  parameters is domain randomisation).
* ``reference`` (N, len(REFERENCE_FIELDS)) -- x*(t) = offset + sum_k A_k sin(w_k t + p_k), used only for the
  metric integrals.
* ``diag``    (N, len(DIAG_FIELDS))   -- per-frame integrals and end-of-frame values.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba as nb
import numpy as np

from ..params import PlantParams, UserInputError
from . import contact as _c
from .contact import kelvin_voigt_step, mo_tangential_step, normal_constraint
from .drive import dc_motor_advance, dc_motor_coefficients, lag_step, position_controller
from .forces import (
    DRAG_LINEAR,
    DRAG_SCHILLER_NAUMANN,
    NO_CELL,
    ForceTable,
    cell_value,
    drag_coefficient,
    far_field,
    force_table,
    half_grad_h2_xz,
    in_cell,
    table_cell,
    table_coords,
    table_in_range,
    wall_factor,
)
from .reference import N_REF_COMPONENTS, REFERENCE_FIELDS, SHAPE0, empty_rows, shapes_at  # noqa: F401

_FM = {'nsz', 'arcp', 'contract', 'afn', 'reassoc'}  # numba fastmath flags of the plant kernels

STATE_FIELDS = ("x", "x_dot", "z", "z_dot", "phi", "phi_dot", "x_m", "x_m_dot", "i_x", "theta_m",
                "theta_m_dot", "i_theta", "regime", "t",
                # the drives' setpoint path: the last frame's command (held for sensor.processing_delay into
                # the next frame) and the setpoints after the drive's bandwidth filter
                "x_m_ref_prev", "theta_ref_prev", "x_m_ref_f", "theta_ref_f")
# index constants: <prefix>_<FIELD NAME IN CAPITALS>, one per entry of the field tuple, in its order
# (tests/test_plant_layout.py checks every constant against its field's name)
(S_X, S_X_DOT, S_Z, S_Z_DOT, S_PHI, S_PHI_DOT, S_X_M, S_X_M_DOT, S_I_X, S_THETA_M, S_THETA_M_DOT, S_I_THETA,
 S_REGIME, S_T, S_X_M_REF_PREV, S_THETA_REF_PREV, S_X_M_REF_F, S_THETA_REF_F) = range(len(STATE_FIELDS))

DIAG_FIELDS = ("e2_int", "e_abs_max", "N2_int", "N_max", "N_over_time", "N_excess_int", "N", "F_mx",
               "F_mz", "F_fr", "regime", "rest_time", "x_ref")
(D_E2_INT, D_E_ABS_MAX, D_N2_INT, D_N_MAX, D_N_OVER_TIME, D_N_EXCESS_INT, D_N, D_F_MX, D_F_MZ, D_F_FR, D_REGIME,
 D_REST_TIME, D_X_REF) = range(len(DIAG_FIELDS))

PARAM_FIELDS = (
    "mass", "inertia", "radius", "weight", "force_constant", "half_x", "half_y", "half_z", "y_offset",
    "magnet_z", "depth",
    "drag_mu", "drag_beta0", "drag_min_gap", "fluid_velocity", "fluid_density", "drag_law", "shear",
    "flow_index", "u_ref", "eps_u",
    "contact_model", "k_c", "c_c", "wall_z", "k_s", "k_d", "b1n", "b3n", "k_r0", "gamma",
    "drive_model", "x_L", "x_R", "x_ke", "x_km", "x_eta", "x_J", "x_b", "x_ratio", "x_kp", "x_kd",
    "th_L", "th_R", "th_ke", "th_km", "th_eta", "th_J", "th_b", "th_ratio", "th_kp", "th_kd",
    "u_max", "x_min", "x_max", "tau_lag", "force_model", "n_limit", "el_const",
    "delay_substeps", "setpoint_alpha",
)
(P_MASS, P_INERTIA, P_RADIUS, P_WEIGHT, P_FORCE_CONSTANT, P_HALF_X, P_HALF_Y, P_HALF_Z, P_Y_OFFSET, P_MAGNET_Z,
 P_DEPTH,
 P_DRAG_MU, P_DRAG_BETA0, P_DRAG_MIN_GAP, P_FLUID_VELOCITY, P_FLUID_DENSITY, P_DRAG_LAW, P_SHEAR, P_FLOW_INDEX,
 P_U_REF, P_EPS_U,
 P_CONTACT_MODEL, P_K_C, P_C_C, P_WALL_Z, P_K_S, P_K_D, P_B1N, P_B3N, P_K_R0, P_GAMMA,
 P_DRIVE_MODEL, P_X_L, P_X_R, P_X_KE, P_X_KM, P_X_ETA, P_X_J, P_X_B, P_X_RATIO, P_X_KP, P_X_KD,
 P_TH_L, P_TH_R, P_TH_KE, P_TH_KM, P_TH_ETA, P_TH_J, P_TH_B, P_TH_RATIO, P_TH_KP, P_TH_KD,
 P_U_MAX, P_X_MIN, P_X_MAX, P_TAU_LAG, P_FORCE_MODEL, P_N_LIMIT, P_EL_CONST,
 P_DELAY_SUBSTEPS, P_SETPOINT_ALPHA) = range(len(PARAM_FIELDS))

CONTACT_CONSTRAINT, CONTACT_KV = 0, 1
DRIVE_DC, DRIVE_LAG = 0, 1
FORCE_TABLE, FORCE_EXACT = 0, 1

DEFAULT_N_LIMIT = 3e-6  # N, paper T1 N_max


def pack_params(params: PlantParams, n_limit: float = DEFAULT_N_LIMIT) -> np.ndarray:
    """The kernel's parameter vector (len(PARAM_FIELDS),) for one ``PlantParams``; derived values computed."""
    mo, fl, ct, dr, mg = params.mo, params.fluid, params.contact, params.drive, params.magnet
    v = {
        "mass": mo.mass, "inertia": mo.inertia, "radius": mo.radius, "weight": params.weight,
        "force_constant": params.force_constant, "half_x": 0.5 * mg.side_x, "half_y": 0.5 * mg.side_y,
        "half_z": 0.5 * mg.side_z, "y_offset": mg.y_offset, "magnet_z": params.magnet_z, "depth": mg.depth,
        "drag_mu": fl.drag_coefficient, "drag_beta0": fl.wall_factor, "drag_min_gap": fl.min_gap,
        "fluid_velocity": fl.velocity, "fluid_density": fl.density,
        "drag_law": DRAG_SCHILLER_NAUMANN if fl.drag_law == "schiller_naumann" else DRAG_LINEAR,
        "shear": float(fl.shear_thinning), "flow_index": fl.flow_index, "u_ref": fl.reference_speed,
        "eps_u": fl.speed_regularization,
        "contact_model": CONTACT_KV if ct.model == "kelvin_voigt" else CONTACT_CONSTRAINT,
        "k_c": ct.stiffness, "c_c": ct.damping, "wall_z": ct.wall_z, "k_s": ct.static_friction,
        "k_d": ct.dynamic_friction, "b1n": ct.stribeck_b1_per_newton, "b3n": ct.stribeck_b3_per_newton,
        "k_r0": ct.rolling_k0, "gamma": ct.rolling_gamma,
        "drive_model": DRIVE_LAG if dr.model == "lag" else DRIVE_DC,
        "x_L": dr.inductance_x, "x_R": dr.resistance_x, "x_ke": dr.backemf_x, "x_km": dr.torque_constant_x,
        "x_eta": dr.efficiency_x, "x_J": dr.inertia_x, "x_b": dr.viscous_x, "x_ratio": dr.transmission,
        "x_kp": dr.kp_x, "x_kd": dr.kd_x,
        "th_L": dr.inductance_theta, "th_R": dr.resistance_theta, "th_ke": dr.backemf_theta,
        "th_km": dr.torque_constant_theta, "th_eta": dr.efficiency_theta, "th_J": dr.inertia_theta,
        "th_b": dr.viscous_theta, "th_ratio": 1.0 / dr.gear_ratio_theta, "th_kp": dr.kp_theta,
        "th_kd": dr.kd_theta, "u_max": dr.voltage_limit, "x_min": dr.x_min, "x_max": dr.x_max,
        "tau_lag": dr.lag_time_constant,
        "force_model": FORCE_EXACT if params.numerics.force_model == "exact" else FORCE_TABLE,
        "n_limit": n_limit, "el_const": params.electrostatic_constant,
        # a new command takes effect this many substeps into the frame (sensor.processing_delay)
        "delay_substeps": round(params.sensor.processing_delay / params.substep),
        # per-substep gain of the drive's setpoint low-pass, 1 - exp(-2 pi f h) (1: no filter)
        "setpoint_alpha": 1.0 if math.isinf(dr.setpoint_bandwidth) else
        -math.expm1(-2.0 * math.pi * dr.setpoint_bandwidth * params.substep),
    }
    return np.array([float(v[k]) for k in PARAM_FIELDS])


def pack_batch(params: PlantParams | Sequence[PlantParams], n_limit: float = DEFAULT_N_LIMIT) -> np.ndarray:
    """(N, len(PARAM_FIELDS)) for a sequence of ``PlantParams`` sharing one geometry and one clock."""
    plist = [params] if isinstance(params, PlantParams) else list(params)
    check_shared(plist)
    return np.stack([pack_params(p, n_limit) for p in plist])


def check_shared(plist: Sequence[PlantParams]) -> None:
    """A batch shares the force table (magnet sides, depth, y offset, grid) and the clock."""
    p0 = plist[0]
    for k, p in enumerate(plist[1:], 1):
        if p.magnet.side_x != p0.magnet.side_x or p.magnet.side_y != p0.magnet.side_y or \
                p.magnet.side_z != p0.magnet.side_z or p.magnet.depth != p0.magnet.depth or \
                p.magnet.y_offset != p0.magnet.y_offset or p.numerics != p0.numerics:
            raise UserInputError(f"plant {k} of the batch has another magnet geometry or numerics than plant 0; "
                             "a batch shares one force table: randomise only non-geometric parameters")
        if p.substeps != p0.substeps or p.substep != p0.substep:
            raise UserInputError(f"plant {k} of the batch has another camera rate or substep than plant 0")


def initial_state(params: PlantParams, n: int = 1, x0: float = 0.0, x_m0: float = 0.0,
                  theta0: float = 0.0) -> np.ndarray:
    """(n, len(STATE_FIELDS)): MO at rest on the wall at x0, magnet at x_m0 with tilt theta0, t = 0."""
    s = np.zeros((n, len(STATE_FIELDS)))
    s[:, S_X] = x0
    s[:, S_Z] = params.contact.wall_z + params.mo.radius
    s[:, S_X_M] = x_m0
    s[:, S_THETA_M] = theta0
    s[:, S_REGIME] = _c.REST
    s[:, S_X_M_REF_PREV] = s[:, S_X_M_REF_F] = x_m0  # the drives have held these setpoints before t = 0
    s[:, S_THETA_REF_PREV] = s[:, S_THETA_REF_F] = theta0
    return s


def reference_array(n: int, amplitude: float = 0.0, omega: float = 0.0, phase: float = 0.0,
                    offset: float = 0.0) -> np.ndarray:
    """(n, len(REFERENCE_FIELDS)) for a single sine x* = offset + A sin(w t + p)."""
    r = empty_rows(n)
    r[:, 0] = offset
    r[:, 1], r[:, 2], r[:, 3] = amplitude, omega, phase
    return r


@nb.njit(cache=True, fastmath=_FM, inline="always")
def _rotor(ref, i, k, t, h):
    """(A sin(w t + p), A cos(w t + p), cos w h, sin w h) of component k: the exact rotation recurrence
    advances it by h per substep; it is re-anchored at every frame start."""
    a = ref[i, 1 + 3 * k]
    w = ref[i, 2 + 3 * k]
    ph = w * t + ref[i, 3 + 3 * k]
    return a * math.sin(ph), a * math.cos(ph), math.cos(w * h), math.sin(w * h)


@nb.njit(cache=True, fastmath=_FM, inline="always")
def _flush(v):
    # Subnormal floats make the compiled step several times slower. Values decaying toward zero (drive
    # currents and speeds, positions settling on a zero setpoint) are flushed once per frame: within one
    # frame nothing decays by the factor 1e-28 it would take to go from 1e-280 to subnormal.
    return 0.0 if abs(v) < 1e-280 else v


@nb.njit(cache=True, fastmath=_FM, inline="always")
def _advance_model(i, state, cmd, prm, ref, tdata, tmeta, diag, n_sub, h, dc, table, constraint, law, shear,
                   electro):
    """One plant over one frame. The model switches are arguments so that ``_advance_one`` can pass
    constants for the default model: its branches then fold away at compile time (fewer live values and
    branches in the substep loop)."""
    p = prm[i]
    x = state[i, S_X]
    xd = state[i, S_X_DOT]
    z = state[i, S_Z]
    zd = state[i, S_Z_DOT]
    phi = state[i, S_PHI]
    phid = state[i, S_PHI_DOT]
    xm = state[i, S_X_M]
    xmd = state[i, S_X_M_DOT]
    ix = state[i, S_I_X]
    th = state[i, S_THETA_M]
    thd = state[i, S_THETA_M_DOT]
    ith = state[i, S_I_THETA]
    regime = int(state[i, S_REGIME])
    t = state[i, S_T]
    xm_new, th_new = cmd[i, 0], cmd[i, 1]  # this frame's command ...
    xm_old, th_old = state[i, S_X_M_REF_PREV], state[i, S_THETA_REF_PREV]  # ... the last one, held until
    k_new = int(p[P_DELAY_SUBSTEPS])  # the processing delay has passed
    alpha = p[P_SETPOINT_ALPHA]
    xm_ref = state[i, S_X_M_REF_F]  # the setpoints the position controllers see (after the bandwidth filter)
    th_ref = state[i, S_THETA_REF_F]
    m = p[P_MASS]
    r = p[P_RADIUS]
    n_lim = p[P_N_LIMIT]
    e2 = 0.0
    emax = 0.0
    n2 = 0.0
    nmax = 0.0
    nover = 0.0
    nexc = 0.0
    rest = 0.0
    n = 0.0
    fmx = 0.0
    fmz = 0.0
    ffr = 0.0
    xr = 0.0
    # substep-invariant values in locals (no loads or divisions inside the loop)
    off = ref[i, 0]
    s0, c0, cw0, sw0 = _rotor(ref, i, 0, t, h)
    s1, c1, cw1, sw1 = _rotor(ref, i, 1, t, h)
    s2, c2, cw2, sw2 = _rotor(ref, i, 2, t, h)
    s3, c3, cw3, sw3 = _rotor(ref, i, 3, t, h)
    multi = ref[i, 4] != 0.0 or ref[i, 7] != 0.0 or ref[i, 10] != 0.0
    # shapes (reference.py): cubic Hermite of (x*, x*') between the frame's ends, evaluated per substep
    shaped = ref[i, SHAPE0] != 0.0
    ga = gb = gc = gd = 0.0
    inv_n = 1.0 / n_sub
    if shaped:
        span = n_sub * h
        xa, va = shapes_at(ref[i], t)
        xb, vb = shapes_at(ref[i], t + span)
        ga, gb = xa, va * span
        gc = 3.0 * (xb - xa) - (2.0 * va + vb) * span
        gd = 2.0 * (xa - xb) + (va + vb) * span
    k_sub = 0
    cx = dc_motor_coefficients(h, p[P_X_L], p[P_X_R], p[P_X_KE], p[P_X_KM], p[P_X_ETA], p[P_X_J], p[P_X_B],
                               p[P_X_RATIO])
    ct = dc_motor_coefficients(h, p[P_TH_L], p[P_TH_R], p[P_TH_KE], p[P_TH_KM], p[P_TH_ETA], p[P_TH_J], p[P_TH_B],
                               p[P_TH_RATIO])
    kpx, kdx, kpt, kdt, umax, tau = p[P_X_KP], p[P_X_KD], p[P_TH_KP], p[P_TH_KD], p[P_U_MAX], p[P_TAU_LAG]
    xmin, xmax = p[P_X_MIN], p[P_X_MAX]
    fc, y0, zm, ha, hb, hc = p[P_FORCE_CONSTANT], p[P_Y_OFFSET], p[P_MAGNET_Z], p[P_HALF_X], p[P_HALF_Y], p[P_HALF_Z]
    wall, beta0, dmin, nu, mu = p[P_WALL_Z], p[P_DRAG_BETA0], p[P_DRAG_MIN_GAP], p[P_FLUID_VELOCITY], p[P_DRAG_MU]
    nflow, uref, epsu, rhof = p[P_FLOW_INDEX], p[P_U_REF], p[P_EPS_U], p[P_FLUID_DENSITY]
    weight, kc, cc, el = p[P_WEIGHT], p[P_K_C], p[P_C_C], p[P_EL_CONST]
    inertia, ks, kd, b1n, b3n, kr0, gamma = p[P_INERTIA], p[P_K_S], p[P_K_D], p[P_B1N], p[P_B3N], p[P_K_R0], p[P_GAMMA]
    cell = NO_CELL  # the force table's bilinear patch around the MO, kept while it stays in the cell
    # without a processing delay or a setpoint filter the setpoints are this frame's command throughout
    setpath = k_new > 0 or alpha < 1.0
    if not setpath:
        xm_ref, th_ref = xm_new, th_new
    for k in range(n_sub):
        # 1. drives -> magnet pose (setpoint: the command in force, through the drive's bandwidth)
        if setpath:
            xm_cmd = xm_new if k >= k_new else xm_old
            th_cmd = th_new if k >= k_new else th_old
            if alpha >= 1.0:
                xm_ref, th_ref = xm_cmd, th_cmd
            else:
                xm_ref += alpha * (xm_cmd - xm_ref)
                th_ref += alpha * (th_cmd - th_ref)
        if dc:
            u1 = position_controller(xm_ref, xm, xmd, kpx, kdx, umax)
            xm, xmd, ix = dc_motor_advance(xm, xmd, ix, u1, h, cx)
            u2 = position_controller(th_ref, th, thd, kpt, kdt, umax)
            th, thd, ith = dc_motor_advance(th, thd, ith, u2, h, ct)
        else:
            xm, xmd, ix = lag_step(xm, xm_ref, h, tau)
            th, thd, ith = lag_step(th, th_ref, h, tau)
        if xm > xmax:  # end stops of the linear stage
            xm = xmax
            xmd = min(xmd, 0.0)
        elif xm < xmin:
            xm = xmin
            xmd = max(xmd, 0.0)
        # 2. magnetic force at the MO
        if table:
            gu, gv = table_coords(tmeta, x - xm, th)
            if not in_cell(cell, gu, gv):
                cell = table_cell(tdata, tmeta, gu, gv) if table_in_range(tmeta, gu) else NO_CELL
            if cell[0] >= 0.0:
                gx, gz = cell_value(cell, gu, gv)
            else:
                gx, gz = far_field(tmeta, x - xm, th)
        else:
            gx, gz = half_grad_h2_xz(x - xm, -y0, z - zm, th, ha, hb, hc)
        fmx = fc * gx
        fmz = fc * gz
        # 3. drag (wall factor from the gap; shear-thinning and C_d(Re) options)
        gap = z - r - wall
        beta = wall_factor(gap, beta0, dmin)
        u = xd - nu
        c_lin = drag_coefficient(abs(u), mu, beta, law, shear, nflow, uref, epsu, rhof, r)
        f_dx = -c_lin * u
        c_rot = drag_coefficient(abs(r * phid), mu, beta, law, shear, nflow, uref, epsu, rhof, r)
        t_d = -(4.0 / 3.0) * c_rot * r * r * phid
        # 4. gravity-buoyancy, the (optional) electrostatic image force toward the wall, normal reaction
        f_el = 0.0
        if electro:
            g_el = max(gap, dmin)
            f_el = el / (g_el * g_el)
        if constraint:
            n = normal_constraint(fmz - f_el, weight, 0.0)
        else:
            f_dz = -mu * (1.0 + r / max(gap, dmin)) * zd
            z, zd, n = kelvin_voigt_step(z, zd, fmz - f_el + f_dz - weight, m, kc, cc, wall + r, h)
        # 5. friction, rolling resistance, regime; integrator
        x, xd, phi, phid, regime, ffr = mo_tangential_step(
            x, xd, phi, phid, regime, fmx + f_dx, t_d, n, m, inertia, r, ks, kd, b1n, b3n, kr0, gamma, h)
        t += h
        # 6. metric integrals (right-rectangle rule on the substep grid)
        s0, c0 = s0 * cw0 + c0 * sw0, c0 * cw0 - s0 * sw0
        xr = off + s0
        if multi:
            s1, c1 = s1 * cw1 + c1 * sw1, c1 * cw1 - s1 * sw1
            s2, c2 = s2 * cw2 + c2 * sw2, c2 * cw2 - s2 * sw2
            s3, c3 = s3 * cw3 + c3 * sw3, c3 * cw3 - s3 * sw3
            xr += s1 + s2 + s3
        if shaped:
            k_sub += 1
            q = k_sub * inv_n
            xr += ga + q * (gb + q * (gc + q * gd))
        e = xr - x
        e2 += e * e * h
        if abs(e) > emax:
            emax = abs(e)
        n2 += n * n * h
        if n > nmax:
            nmax = n
        if n > n_lim:
            nover += h
            nexc += (n - n_lim) * h
        if regime == _c.REST:
            rest += h
    state[i, S_X] = _flush(x)
    state[i, S_X_DOT] = _flush(xd)
    state[i, S_Z] = _flush(z)
    state[i, S_Z_DOT] = _flush(zd)
    state[i, S_PHI] = _flush(phi)
    state[i, S_PHI_DOT] = _flush(phid)
    state[i, S_X_M] = _flush(xm)
    state[i, S_X_M_DOT] = _flush(xmd)
    state[i, S_I_X] = _flush(ix)
    state[i, S_THETA_M] = _flush(th)
    state[i, S_THETA_M_DOT] = _flush(thd)
    state[i, S_I_THETA] = _flush(ith)
    state[i, S_REGIME] = regime
    state[i, S_T] = t
    state[i, S_X_M_REF_PREV] = xm_new
    state[i, S_THETA_REF_PREV] = th_new
    state[i, S_X_M_REF_F] = xm_ref
    state[i, S_THETA_REF_F] = th_ref
    d = diag[i]
    d[D_E2_INT] = e2
    d[D_E_ABS_MAX] = emax
    d[D_N2_INT] = n2
    d[D_N_MAX] = nmax
    d[D_N_OVER_TIME] = nover
    d[D_N_EXCESS_INT] = nexc
    d[D_N] = n
    d[D_F_MX] = fmx
    d[D_F_MZ] = fmz
    d[D_F_FR] = ffr
    d[D_REGIME] = regime
    d[D_REST_TIME] = rest
    d[D_X_REF] = xr


@nb.njit(cache=True, fastmath=_FM)
def _advance_one(i, state, cmd, prm, ref, tdata, tmeta, diag, n_sub, h):
    p = prm[i]
    dc = p[P_DRIVE_MODEL] == DRIVE_DC
    table = p[P_FORCE_MODEL] == FORCE_TABLE
    constraint = p[P_CONTACT_MODEL] == CONTACT_CONSTRAINT
    law = int(p[P_DRAG_LAW])
    shear = p[P_SHEAR] != 0.0
    electro = p[P_EL_CONST] != 0.0
    if dc and table and constraint and law == DRAG_LINEAR and not shear and not electro:
        # the default model (both profiles but R's drag law), compiled with its switches as constants
        _advance_model(i, state, cmd, prm, ref, tdata, tmeta, diag, n_sub, h, True, True, True, DRAG_LINEAR,
                       False, False)
    else:
        _advance_model(i, state, cmd, prm, ref, tdata, tmeta, diag, n_sub, h, dc, table, constraint, law,
                       shear, electro)


@nb.njit(cache=True, fastmath=_FM)
def _advance_serial(state, cmd, prm, ref, tdata, tmeta, diag, n_sub, h):
    for i in range(state.shape[0]):
        _advance_one(i, state, cmd, prm, ref, tdata, tmeta, diag, n_sub, h)


@nb.njit(cache=True, fastmath=_FM, parallel=True)
def _advance_parallel(state, cmd, prm, ref, tdata, tmeta, diag, n_sub, h):
    for i in nb.prange(state.shape[0]):
        _advance_one(i, state, cmd, prm, ref, tdata, tmeta, diag, n_sub, h)


PARALLEL_THRESHOLD = 64  # below it, thread start-up costs more than it saves (measured, benchmarks/)


def advance(state: np.ndarray, command: np.ndarray, packed: np.ndarray, reference: np.ndarray,
            table: ForceTable, substeps: int, substep: float, diag: np.ndarray) -> None:
    """In-place form of ``plant_step`` for the envs' hot path: overwrites ``state`` and ``diag``.

    All arrays must be C-contiguous float64 with the batch first; no checks here (``plant_step`` checks).
    """
    fn = _advance_parallel if state.shape[0] >= PARALLEL_THRESHOLD else _advance_serial
    fn(state, command, packed, reference, table.data, table.meta, diag, substeps, substep)


def plant_step(state, command, params: PlantParams | Sequence[PlantParams] | np.ndarray,
               reference=None, *, plant_params: PlantParams | None = None):
    """Advance a batch of plants by one control period; pure (inputs are not modified).

    Args:
        state: (N, len(STATE_FIELDS)) or (len(STATE_FIELDS),); see ``initial_state``.
        command: (N, 2) or (2,) drive setpoints (x_m_ref [m], theta_ref [rad]).
        params: a ``PlantParams`` (shared), a sequence of N of them, or an already packed (N, P) array
            (then ``plant_params`` supplies geometry and clock).
        reference: optional (N, len(REFERENCE_FIELDS)) for the error integrals; zeros by default.

    Returns ``(new_state, diag)`` with ``diag`` (N, len(DIAG_FIELDS)) (see ``DIAG_FIELDS``).
    """
    st = np.array(state, dtype=np.float64, ndmin=2, order="C", copy=True)
    n = st.shape[0]
    if st.shape[1] != len(STATE_FIELDS):
        raise UserInputError(f"state must have {len(STATE_FIELDS)} columns {STATE_FIELDS}, got {st.shape}")
    cmd = np.array(command, dtype=np.float64, ndmin=2, order="C", copy=True)
    if cmd.shape[0] == 1 and n > 1:
        cmd = np.repeat(cmd, n, axis=0)
    if cmd.shape != (n, 2) or not np.all(np.isfinite(cmd)):
        raise UserInputError(f"command must be finite with shape ({n}, 2) = (x_m_ref [m], theta_ref [rad]), "
                         f"got {np.asarray(command)!r}")
    if isinstance(params, np.ndarray):
        if plant_params is None:
            raise UserInputError("a packed parameter array needs plant_params= for geometry and clock")
        packed, p0 = np.ascontiguousarray(params, dtype=np.float64), plant_params
        if packed.ndim == 1:
            packed = packed[None]
    else:
        plist = [params] if isinstance(params, PlantParams) else list(params)
        p0 = plist[0]
        packed = pack_batch(plist)
    if packed.shape[0] == 1 and n > 1:
        packed = np.repeat(packed, n, axis=0)
    if packed.shape != (n, len(PARAM_FIELDS)):
        raise UserInputError(f"{packed.shape[0]} parameter sets for {n} states")
    ref = np.zeros((n, len(REFERENCE_FIELDS))) if reference is None else np.array(
        reference, dtype=np.float64, ndmin=2, order="C")
    if ref.shape[0] == 1 and n > 1:
        ref = np.repeat(ref, n, axis=0)
    diag = np.zeros((n, len(DIAG_FIELDS)))
    advance(st, cmd, packed, ref, force_table(p0), p0.substeps, p0.substep, diag)
    return st, diag
