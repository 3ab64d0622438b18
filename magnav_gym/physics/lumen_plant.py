"""The plant step of MagNav-Lumen: a batch of MOs on the floor of 2-D lumens under a four-axis magnet
(docs/model.md §7.7-7.12).

The same design as MagNav-v0's ``plant.plant_step`` (docs/model.md §5.5), stage by stage and reusing its
functions, with every horizontal quantity a 2-vector:

    four drives (Eq. 10 or lag) -> magnet pose (x_m, y_m, psi, theta) -> magnetic force (§7.3 / §7.4)
    -> drag (wall factor, shear-thinning) -> floor normal reaction (constraint or Kelvin-Voigt)
    -> side-wall reaction -> friction, rolling resistance and regime in vector form -> integrator
    -> side-wall projection and wall friction -> metric integrals.

With every y component zero (a straight lumen along x, y_m = 0, psi = 0, no side contact) each substep
executes MagNav-v0's arithmetic: the vector helpers (``_norm``, ``_unit``) take the 1-D path for a zero
y component, so the 2-D plant reproduces ``plant_step`` (tests/test_lumen_plant.py).

Arrays (float64, batch first, N envs):

* ``state``     (N, len(STATE_FIELDS)), see ``STATE_FIELDS`` and ``initial_state``.
* ``command``   (N, 4) drive setpoints (x_m_ref [m], y_m_ref [m], psi_ref [rad], theta_ref [rad]), held over
  the frame.
* ``reference`` (N, len(REFERENCE_FIELDS)): the reference point and its velocity at the frame's start and end
  (x*, y*, x*', y*'), interpolated per substep by the cubic Hermite (only the metric integrals use it).
* ``diag``      (N, len(DIAG_FIELDS)): per-frame integrals and end-of-frame values.
* ``lumen``     a ``Lumen`` (one channel for every env) or a ``LumenBatch`` (one per env).

Lumen arrays (the format shared with ``lumen_geometry``): a centreline sampled at uniform arc length,
``points`` (m, 2) in metres, unit ``tangents`` (m, 2), the arc-length step ``ds`` (m) and the ``half_width``
w/2 (m), m >= 2. The side walls are the offset of the polyline itself (its Euclidean distance field, which is
continuous across vertices); the tangents give the flow direction. The first and last segments continue
beyond the ends (open ends).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from ..params import ParameterError, PlantParams, UserInputError, _nonnegative, _p, _positive
from . import contact as _c
from .contact import _sgn, kelvin_voigt_step, kinetic_friction, normal_constraint
from .drive import dc_motor_advance, dc_motor_coefficients, lag_step, position_controller
from .forces import DRAG_LINEAR, drag_coefficient, wall_factor
from .lumen_field import lumen_half_grad_h2
from .lumen_table import LUMEN_NO_CELL, lumen_force_table, lumen_table_lookup_cached
from .plant import (CONTACT_CONSTRAINT, DEFAULT_N_LIMIT, DRIVE_DC, FORCE_TABLE, P_B1N, P_B3N, P_C_C,
                    P_CONTACT_MODEL, P_DELAY_SUBSTEPS, P_DRAG_BETA0, P_DRAG_LAW, P_DRAG_MIN_GAP,
                    P_DRAG_MU, P_DRIVE_MODEL, P_EL_CONST, P_EPS_U, P_FLOW_INDEX, P_FLUID_DENSITY,
                    P_FLUID_VELOCITY, P_FORCE_CONSTANT, P_FORCE_MODEL, P_GAMMA, P_HALF_X, P_HALF_Y, P_HALF_Z,
                    P_INERTIA, P_K_C, P_K_D, P_K_R0, P_K_S, P_MAGNET_Z, P_MASS, P_N_LIMIT, P_RADIUS,
                    P_SETPOINT_ALPHA, P_SHEAR, P_TAU_LAG, P_TH_B, P_TH_J, P_TH_KD, P_TH_KE, P_TH_KM, P_TH_KP,
                    P_TH_L, P_TH_R, P_TH_ETA, P_TH_RATIO, P_U_MAX, P_U_REF, P_WALL_Z, P_WEIGHT, P_X_B,
                    P_X_ETA, P_X_J, P_X_KD, P_X_KE, P_X_KM, P_X_KP, P_X_L, P_X_MAX, P_X_MIN, P_X_R,
                    P_X_RATIO, PARAM_FIELDS, _flush, check_shared, pack_params)

_FM = {'nsz', 'arcp', 'contract', 'afn', 'reassoc'}  # the plant kernels' fastmath flags (as plant.py)

STATE_FIELDS = ("x", "y", "x_dot", "y_dot", "z", "z_dot",
                # rolling: phi_dot = (phi_x_dot, phi_y_dot) with v = r phi_dot when rolling without slip, i.e.
                # the angular velocity is (-phi_y_dot, phi_x_dot, 0); phi_x, phi_y are their time integrals
                "phi_x", "phi_y", "phi_x_dot", "phi_y_dot",
                "x_m", "x_m_dot", "i_x", "y_m", "y_m_dot", "i_y", "psi", "psi_dot", "i_psi",
                "theta_m", "theta_m_dot", "i_theta", "regime", "t",
                # the closest centreline segment (the local search starts there; NO_SEG: search all)
                "seg",
                # the drives' setpoint path (as plant.py): last frame's command and the filtered setpoints
                "x_m_ref_prev", "y_m_ref_prev", "psi_ref_prev", "theta_ref_prev",
                "x_m_ref_f", "y_m_ref_f", "psi_ref_f", "theta_ref_f")
(S_X, S_Y, S_X_DOT, S_Y_DOT, S_Z, S_Z_DOT, S_PHI_X, S_PHI_Y, S_PHI_X_DOT, S_PHI_Y_DOT,
 S_X_M, S_X_M_DOT, S_I_X, S_Y_M, S_Y_M_DOT, S_I_Y, S_PSI, S_PSI_DOT, S_I_PSI,
 S_THETA_M, S_THETA_M_DOT, S_I_THETA, S_REGIME, S_T, S_SEG,
 S_X_M_REF_PREV, S_Y_M_REF_PREV, S_PSI_REF_PREV, S_THETA_REF_PREV,
 S_X_M_REF_F, S_Y_M_REF_F, S_PSI_REF_F, S_THETA_REF_F) = range(len(STATE_FIELDS))

DIAG_FIELDS = ("e2_int", "e_max", "N2_int", "N_max", "N_over_time", "N_excess_int",
               "N_side2_int", "N_side_max", "side_time", "N", "N_side",
               "F_mx", "F_my", "F_mz", "F_frx", "F_fry", "F_side_fr", "regime", "rest_time",
               "x_ref", "y_ref", "along", "cross")
(D_E2_INT, D_E_MAX, D_N2_INT, D_N_MAX, D_N_OVER_TIME, D_N_EXCESS_INT,
 D_N_SIDE2_INT, D_N_SIDE_MAX, D_SIDE_TIME, D_N, D_N_SIDE,
 D_F_MX, D_F_MY, D_F_MZ, D_F_FRX, D_F_FRY, D_F_SIDE_FR, D_REGIME, D_REST_TIME,
 D_X_REF, D_Y_REF, D_ALONG, D_CROSS) = range(len(DIAG_FIELDS))

REFERENCE_FIELDS = ("x0", "y0", "vx0", "vy0", "x1", "y1", "vx1", "vy1")

# the parameters beyond MagNav-v0's PARAM_FIELDS (the y axis uses the x axis's constants)
LPARAM_FIELDS = ("y_min", "y_max", "ps_L", "ps_R", "ps_ke", "ps_km", "ps_eta", "ps_J", "ps_b", "ps_ratio",
                 "ps_kp", "ps_kd", "side_mu", "side_tol")
(L_Y_MIN, L_Y_MAX, L_PS_L, L_PS_R, L_PS_KE, L_PS_KM, L_PS_ETA, L_PS_J, L_PS_B, L_PS_RATIO, L_PS_KP, L_PS_KD,
 L_SIDE_MU, L_SIDE_TOL) = range(len(LPARAM_FIELDS))

NO_SEG = -1.0  # state "seg" at reset: the first substep searches the whole centreline


# ---------------------------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class LumenDriveParams:
    """The axes MagNav-v0 does not have: the y stage and the yaw stage (docs/model.md §7.9).

    The y stage shares the x stage's motor, transmission and controller (``DriveParams.*_x``); only its travel
    is its own. The yaw stage is a rotary drive like the tilt's; psi is a multi-turn angle without end stops.
    """

    y_min: float = _p(-0.06, "m", "issue 23: travel +-60 mm", "lower end stop of the y stage")
    y_max: float = _p(0.06, "m", "issue 23: travel +-60 mm", "upper end stop of the y stage")
    torque_constant_psi: float = _p(0.16, "N m/A", "reconstructed: the tilt motor's (paper T3 k_m2)")
    backemf_psi: float = _p(0.15, "V s/rad", "reconstructed: the tilt motor's (paper T3 k_e2)")
    efficiency_psi: float = _p(0.9, "-", "reconstructed: the tilt motor's (paper T3)")
    inductance_psi: float = _p(4.5e-3, "H", "reconstructed: the tilt motor's (paper T3 L_a2)")
    resistance_psi: float = _p(0.8, "ohm", "reconstructed: the tilt motor's (paper T3 R_a2)")
    gear_ratio_psi: float = _p(20.0, "-", "reconstructed: as the tilt's, max yaw rate ~8 rad/s at 24 V")
    rotor_inertia_psi: float = _p(1e-5, "kg m^2", "reconstructed: as the tilt's")
    holder_inertia_psi: float = _p(
        1e-4, "kg m^2", "reconstructed: magnet, holder and tilt stage (~0.3 kg at ~20 mm) about the vertical")
    viscous_psi: float = _p(1e-5, "N m s/rad", "reconstructed: as the tilt's")
    kp_psi: float = _p(60.0, "V/rad", "reconstructed: as the tilt's (closed-loop time constant ~50 ms)")
    kd_psi: float = _p(0.0, "V s/rad", "reconstructed: as the tilt's")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _positive(self, "torque_constant_psi", "backemf_psi", "efficiency_psi", "inductance_psi",
                  "resistance_psi", "gear_ratio_psi", "rotor_inertia_psi", "holder_inertia_psi", "kp_psi")
        _nonnegative(self, "viscous_psi", "kd_psi")
        if self.efficiency_psi > 1:
            raise ParameterError("LumenDriveParams.efficiency_psi: must be <= 1 (a fraction, not a percentage)")
        for n in ("y_min", "y_max"):
            if not math.isfinite(getattr(self, n)):
                raise ParameterError(f"LumenDriveParams.{n} = {getattr(self, n)!r} m: must be finite")
        if not self.y_min < self.y_max:
            raise ParameterError(f"LumenDriveParams.y_min = {self.y_min} must be < y_max = {self.y_max}")

    @property
    def inertia_psi(self) -> float:
        """Motor-side inertia J_psi = J_r + J_h / i^2."""
        return self.rotor_inertia_psi + self.holder_inertia_psi / self.gear_ratio_psi**2


@dataclass(frozen=True)
class SideWallParams:
    """The lumen's side walls (docs/model.md §7.10): a unilateral constraint with Coulomb friction."""

    friction: float = _p(0.15, "-", "reconstructed: the floor's pair (paper T1/T3 k_frD), the same silicone "
                         "MO on the same wall material", "Coulomb coefficient mu_w along the side wall")
    tolerance: float = _p(1e-9, "m", "reconstructed: the MO counts as touching a wall within this gap",
                          "contact band of the side-wall constraint")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _nonnegative(self, "friction")
        _positive(self, "tolerance")
        if self.tolerance > 1e-6:
            raise ParameterError(f"SideWallParams.tolerance = {self.tolerance} m: at most 1e-6 m (the contact "
                                 "band, not a clearance)")


@dataclass(frozen=True)
class LumenPlantParams:
    """Everything the 2-D plant needs: MagNav-v0's ``PlantParams`` plus the new axes and the side walls."""

    plant: PlantParams = field(default_factory=PlantParams)
    drive: LumenDriveParams = field(default_factory=LumenDriveParams)
    side: SideWallParams = field(default_factory=SideWallParams)

    def __post_init__(self) -> None:
        if not isinstance(self.plant, PlantParams):
            raise ParameterError(f"LumenPlantParams.plant must be a PlantParams, got {type(self.plant).__name__}")


def pack_lumen_params(params: LumenPlantParams) -> np.ndarray:
    """(len(LPARAM_FIELDS),): the kernel's vector of the new parameters; derived values computed."""
    d, s = params.drive, params.side
    v = {"y_min": d.y_min, "y_max": d.y_max, "ps_L": d.inductance_psi, "ps_R": d.resistance_psi,
         "ps_ke": d.backemf_psi, "ps_km": d.torque_constant_psi, "ps_eta": d.efficiency_psi,
         "ps_J": d.inertia_psi, "ps_b": d.viscous_psi, "ps_ratio": 1.0 / d.gear_ratio_psi,
         "ps_kp": d.kp_psi, "ps_kd": d.kd_psi, "side_mu": s.friction, "side_tol": s.tolerance}
    return np.array([float(v[k]) for k in LPARAM_FIELDS])


# ---------------------------------------------------------------------------------------------- lumens
@dataclass(frozen=True, eq=False)
class Lumen:
    """A centreline sampled at uniform arc length and the half-width (the module docstring's format)."""

    points: np.ndarray
    tangents: np.ndarray
    ds: float
    half_width: float

    def __post_init__(self) -> None:
        pts = np.ascontiguousarray(self.points, dtype=np.float64)
        tan = np.ascontiguousarray(self.tangents, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
            raise UserInputError(f"lumen points must have shape (m, 2) with m >= 2 (metres), got {pts.shape}")
        if tan.shape != pts.shape:
            raise UserInputError(f"lumen tangents must have the points' shape {pts.shape}, got {tan.shape}")
        if not (np.isfinite(pts).all() and np.isfinite(tan).all()):
            raise UserInputError("lumen points and tangents must be finite")
        if not np.allclose(np.hypot(tan[:, 0], tan[:, 1]), 1.0, rtol=0, atol=1e-9):
            raise UserInputError("lumen tangents must be unit vectors (|t| = 1 to 1e-9)")
        for n in ("ds", "half_width"):
            v = getattr(self, n)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise UserInputError(f"lumen {n} = {v!r} m: must be a finite number > 0")
        seg = np.hypot(*np.diff(pts, axis=0).T)
        if seg.min() <= 0.0 or seg.max() > self.ds * (1 + 1e-6):
            raise UserInputError(f"lumen points must be sampled at arc-length step ds = {self.ds} m: chords range "
                                 f"{seg.min():.3g}-{seg.max():.3g} m")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "tangents", tan)

    @property
    def n_points(self) -> int:
        return self.points.shape[0]


def straight_lumen(length: float, width: float, start=(0.0, 0.0), angle: float = 0.0,
                   ds: float = 1e-3) -> Lumen:
    """A straight channel of ``length`` (m) and ``width`` (m) from ``start`` at ``angle`` (rad) from +x."""
    if not (math.isfinite(length) and length > 0 and math.isfinite(ds) and ds > 0):
        raise UserInputError(f"straight_lumen: length = {length!r} m and ds = {ds!r} m must be finite and > 0")
    m = max(2, int(math.ceil(length / ds - 1e-9)) + 1)
    s = np.arange(m) * (length / (m - 1))
    c, sn = math.cos(angle), math.sin(angle)
    if angle == 0.0:
        c, sn = 1.0, 0.0
    pts = np.column_stack([start[0] + c * s, start[1] + sn * s])
    tan = np.tile([c, sn], (m, 1))
    return Lumen(pts, tan, length / (m - 1), 0.5 * width)


@dataclass(frozen=True, eq=False)
class LumenBatch:
    """K lumens padded to one array: points, tangents (K, m_max, 2), n_points (K,), ds, half_width (K,)."""

    points: np.ndarray
    tangents: np.ndarray
    n_points: np.ndarray
    ds: np.ndarray
    half_width: np.ndarray

    @staticmethod
    def of(lumens: Lumen | Sequence[Lumen]) -> LumenBatch:
        ls = [lumens] if isinstance(lumens, Lumen) else list(lumens)
        if not ls or not all(isinstance(x, Lumen) for x in ls):
            raise UserInputError("lumen must be a Lumen or a sequence of Lumen (lumen_plant.straight_lumen, "
                                 "lumen_geometry)")
        mm = max(x.n_points for x in ls)
        pts = np.zeros((len(ls), mm, 2))
        tan = np.zeros((len(ls), mm, 2))
        for k, x in enumerate(ls):
            pts[k, :x.n_points] = x.points
            tan[k, :x.n_points] = x.tangents
        return LumenBatch(pts, tan, np.array([x.n_points for x in ls], dtype=np.int64),
                          np.array([x.ds for x in ls]), np.array([x.half_width for x in ls]))


# ---------------------------------------------------------------------------------------------- kernels
@nb.njit(cache=True, fastmath=_FM, inline="always")
def _norm(x, y):
    """|(x, y)|; |x| itself when y = 0 (the 1-D arithmetic, and no underflow of x^2)."""
    return abs(x) if y == 0.0 else math.sqrt(x * x + y * y)


@nb.njit(cache=True, fastmath=_FM, inline="always")
def _unit(x, y):
    """(x, y) / |(x, y)|, (0, 0) for the zero vector; (sgn x, 0) when y = 0 (the 1-D sign)."""
    if y == 0.0:
        return _sgn(x), 0.0
    n = math.sqrt(x * x + y * y)
    return x / n, y / n


@nb.njit(cache=True, fastmath=_FM, inline="always")
def mo_tangential_step_2d(x, y, xd, yd, px, py, pxd, pyd, regime, fax, fay, tax, tay, n, m, inertia, r, k_s,
                          k_d, b1n, b3n, k_r0, gamma, h):
    """``contact.mo_tangential_step`` in vector form (docs/model.md §7.8): position, velocity, rolled angle and
    rolling rate are 2-vectors, slip v_s = v - r phi_dot; the stick tests use magnitudes, kinetic friction
    and rolling resistance oppose the slip and rolling directions. With every y component 0 it executes the
    1-D step's arithmetic. Returns (x, y, x', y', phi_x, phi_y, phi_x', phi_y', regime, F_frx, F_fry)."""
    m_roll = n * (k_r0 + gamma * n)
    if regime == _c.REST:
        if _norm(fax, fay) <= k_s * n and _norm(r * fax + tax, r * fay + tay) <= m_roll:
            return x, y, 0.0, 0.0, px, py, 0.0, 0.0, _c.REST, -fax, -fay
        if m_roll / r <= k_s * n:
            regime = _c.ROLL
        else:
            regime = _c.SLIDE
    sx = 0.0
    sy = 0.0
    if regime == _c.ROLL:
        drx = fax + tax / r  # the drive of the rolling sphere
        dry = fay + tay / r
        if yd == 0.0 and dry == 0.0:
            ex, ey = _unit(xd, 0.0)  # on a line: MagNav-v0's direction, its sign
            if ex == 0.0:
                ex, ey = _unit(drx, 0.0)
        else:
            # the rolling resistance opposes the new velocity (implicit in the direction: an explicit
            # direction makes the transverse velocity grow by k_r N h / (r m_eff |v|) per substep)
            ex, ey = _unit(xd + h * drx / (m + inertia / (r * r)), yd + h * dry / (m + inertia / (r * r)))
        xdd = (drx - ex * m_roll / r) / (m + inertia / (r * r))
        ydd = (dry - ey * m_roll / r) / (m + inertia / (r * r))
        ffx = m * xdd - fax
        ffy = m * ydd - fay
        if _norm(ffx, ffy) <= k_s * n:
            xdn = xd + h * xdd
            ydn = yd + h * ydd
            if xdn * ex + ydn * ey <= 0.0:  # the rolling resistance stops it within the step
                return x, y, 0.0, 0.0, px, py, 0.0, 0.0, _c.REST, ffx, ffy
            return (x + h * xdn, y + h * ydn, xdn, ydn, px + h * xdn / r, py + h * ydn / r, xdn / r, ydn / r,
                    _c.ROLL, ffx, ffy)
        regime = _c.SLIDE
        sx, sy = _unit(-ffx, -ffy)
    vsx = xd - r * pxd
    vsy = yd - r * pyd
    if sx == 0.0 and sy == 0.0:
        if vsx != 0.0 or vsy != 0.0:
            sx, sy = _unit(vsx, vsy)
        else:
            sx, sy = _unit(fax, fay)
    fk = kinetic_friction(_norm(vsx, vsy), n, k_d, b1n, b3n)
    ffx = -sx * fk
    ffy = -sy * fk
    xdn = xd + h * (fax + ffx) / m
    ydn = yd + h * (fay + ffy) / m
    drx = -r * ffx + tax
    dry = -r * ffy + tay
    if pxd == 0.0 and pyd == 0.0 and _norm(drx, dry) <= m_roll:
        pxn = 0.0
        pyn = 0.0
    else:
        if pyd == 0.0 and dry == 0.0:
            qx, qy = _unit(pxd, 0.0)  # on a line: MagNav-v0's
            if qx == 0.0:
                qx, qy = _unit(drx, 0.0)
        else:
            qx, qy = _unit(pxd + h * drx / inertia, pyd + h * dry / inertia)  # implicit direction (as ROLL)
        pxn = pxd + h * (drx - qx * m_roll) / inertia
        pyn = pyd + h * (dry - qy * m_roll) / inertia
        if (pxd != 0.0 or pyd != 0.0) and pxn * qx + pyn * qy < 0.0:
            pxn = 0.0
            pyn = 0.0
    if (xdn - r * pxn) * sx + (ydn - r * pyn) * sy <= 0.0:
        xdn = (m * xdn + inertia * pxn / r) / (m + inertia / (r * r))
        ydn = (m * ydn + inertia * pyn / r) / (m + inertia / (r * r))
        pxn = xdn / r
        pyn = ydn / r
        if xdn == 0.0 and ydn == 0.0:
            return x, y, 0.0, 0.0, px, py, 0.0, 0.0, _c.REST, ffx, ffy
        return x + h * xdn, y + h * ydn, xdn, ydn, px + h * pxn, py + h * pyn, pxn, pyn, _c.ROLL, ffx, ffy
    reg = _c.SLIDE if pxn == 0.0 and pyn == 0.0 else _c.ROLL_SLIP
    return x + h * xdn, y + h * ydn, xdn, ydn, px + h * pxn, py + h * pyn, pxn, pyn, reg, ffx, ffy


@nb.njit(cache=True, fastmath=_FM, inline="always")
def _seg_param(pts, k, x, y):
    """Projection parameter of (x, y) on segment k (0 at pts[k], 1 at pts[k + 1])."""
    ax = pts[k, 0]
    ay = pts[k, 1]
    bx = pts[k + 1, 0] - ax
    by = pts[k + 1, 1] - ay
    return ((x - ax) * bx + (y - ay) * by) / (bx * bx + by * by)


@nb.njit(cache=True, fastmath=_FM)
def closest_on_centreline(pts, tans, m, k, x, y):
    """The closest point of the polyline pts[:m] to (x, y), searched locally from segment k (k < 0: all).

    Returns (k, lam, cx, cy, tx, ty): the segment, the parameter on it (unclamped beyond the open ends), the
    closest point and the unit flow tangent there (the tangents interpolated). The local search walks to the
    neighbouring segment while the projection leaves the current one; it is exact while the MO moves less
    than a segment per call and the lumen does not come back within its width of itself (lumen_geometry's
    checks)."""
    last = m - 2
    if k < 0:
        best = 1e300
        k = 0
        for j in range(last + 1):
            lam = min(max(_seg_param(pts, j, x, y), 0.0), 1.0)
            dx = x - (pts[j, 0] + lam * (pts[j + 1, 0] - pts[j, 0]))
            dy = y - (pts[j, 1] + lam * (pts[j + 1, 1] - pts[j, 1]))
            d2 = dx * dx + dy * dy
            if d2 < best:
                best = d2
                k = j
    elif k > last:
        k = last
    lam = _seg_param(pts, k, x, y)
    for _ in range(m):
        if lam > 1.0 and k < last:
            nxt = _seg_param(pts, k + 1, x, y)
            if nxt <= 0.0:  # beyond the vertex on both sides: the vertex is the closest point
                lam = 1.0
                break
            k += 1
            lam = nxt
        elif lam < 0.0 and k > 0:
            prv = _seg_param(pts, k - 1, x, y)
            if prv >= 1.0:
                lam = 0.0
                break
            k -= 1
            lam = prv
        else:
            break
    if k > 0 and lam < 0.0:
        lam = 0.0
    if k < last and lam > 1.0:
        lam = 1.0
    cx = pts[k, 0] + lam * (pts[k + 1, 0] - pts[k, 0])
    cy = pts[k, 1] + lam * (pts[k + 1, 1] - pts[k, 1])
    w = min(max(lam, 0.0), 1.0)
    tx, ty = _unit(tans[k, 0] + w * (tans[k + 1, 0] - tans[k, 0]), tans[k, 1] + w * (tans[k + 1, 1] - tans[k, 1]))
    return k, lam, cx, cy, tx, ty


@nb.njit(cache=True, fastmath=_FM, inline="always")
def _wall_normal(x, y, cx, cy, tx, ty):
    """(|d|, the signed cross-track distance d (+ left of the flow), outward unit normal) of (x, y) from its closest
    centreline point."""
    dx = x - cx
    dy = y - cy
    dist = _norm(dx, dy)
    if dist > 0.0:
        return dist, dist if tx * dy - ty * dx >= 0.0 else -dist, dx / dist, dy / dist
    return 0.0, 0.0, -ty, tx


@nb.njit(cache=True, fastmath=_FM, inline="always")
def _lumen_model(i, state, cmd, prm, lprm, ref, tdata, tmeta, pts, tans, npts, hw, diag, n_sub, h, dc, table,
                 constraint, law, shear, electro):
    """One plant over one frame (the switches as in plant._advance_model)."""
    p = prm[i]
    q = lprm[i]
    kl = i if pts.shape[0] > 1 else 0
    lp = pts[kl]
    lt = tans[kl]
    mpts = npts[kl]
    half = hw[kl]
    x = state[i, S_X]
    y = state[i, S_Y]
    xd = state[i, S_X_DOT]
    yd = state[i, S_Y_DOT]
    z = state[i, S_Z]
    zd = state[i, S_Z_DOT]
    phx = state[i, S_PHI_X]
    phy = state[i, S_PHI_Y]
    phxd = state[i, S_PHI_X_DOT]
    phyd = state[i, S_PHI_Y_DOT]
    xm = state[i, S_X_M]
    xmd = state[i, S_X_M_DOT]
    ix = state[i, S_I_X]
    ym = state[i, S_Y_M]
    ymd = state[i, S_Y_M_DOT]
    iy = state[i, S_I_Y]
    ps = state[i, S_PSI]
    psd = state[i, S_PSI_DOT]
    ips = state[i, S_I_PSI]
    th = state[i, S_THETA_M]
    thd = state[i, S_THETA_M_DOT]
    ith = state[i, S_I_THETA]
    regime = int(state[i, S_REGIME])
    t = state[i, S_T]
    seg = int(state[i, S_SEG])
    xm_new, ym_new, ps_new, th_new = cmd[i, 0], cmd[i, 1], cmd[i, 2], cmd[i, 3]
    xm_old, ym_old = state[i, S_X_M_REF_PREV], state[i, S_Y_M_REF_PREV]
    ps_old, th_old = state[i, S_PSI_REF_PREV], state[i, S_THETA_REF_PREV]
    k_new = int(p[P_DELAY_SUBSTEPS])
    alpha = p[P_SETPOINT_ALPHA]
    xm_ref, ym_ref = state[i, S_X_M_REF_F], state[i, S_Y_M_REF_F]
    ps_ref, th_ref = state[i, S_PSI_REF_F], state[i, S_THETA_REF_F]
    m = p[P_MASS]
    r = p[P_RADIUS]
    n_lim = p[P_N_LIMIT]
    e2 = 0.0
    emax = 0.0
    n2 = 0.0
    nmax = 0.0
    nover = 0.0
    nexc = 0.0
    ns2 = 0.0
    nsmax = 0.0
    stime = 0.0
    rest = 0.0
    n = 0.0
    nside = 0.0
    fmx = 0.0
    fmy = 0.0
    fmz = 0.0
    ffx = 0.0
    ffy = 0.0
    fsw = 0.0
    xr = 0.0
    yr = 0.0
    # the reference point: cubic Hermite of (point, velocity) between the frame's ends
    span = n_sub * h
    inv_n = 1.0 / n_sub
    xa, ya, vxa, vya = ref[i, 0], ref[i, 1], ref[i, 2], ref[i, 3]
    xb, yb, vxb, vyb = ref[i, 4], ref[i, 5], ref[i, 6], ref[i, 7]
    gbx, gby = vxa * span, vya * span
    gcx = 3.0 * (xb - xa) - (2.0 * vxa + vxb) * span
    gcy = 3.0 * (yb - ya) - (2.0 * vya + vyb) * span
    gdx = 2.0 * (xa - xb) + (vxa + vxb) * span
    gdy = 2.0 * (ya - yb) + (vya + vyb) * span
    cx_ = dc_motor_coefficients(h, p[P_X_L], p[P_X_R], p[P_X_KE], p[P_X_KM], p[P_X_ETA], p[P_X_J], p[P_X_B],
                                p[P_X_RATIO])
    ct_ = dc_motor_coefficients(h, p[P_TH_L], p[P_TH_R], p[P_TH_KE], p[P_TH_KM], p[P_TH_ETA], p[P_TH_J],
                                p[P_TH_B], p[P_TH_RATIO])
    cp_ = dc_motor_coefficients(h, q[L_PS_L], q[L_PS_R], q[L_PS_KE], q[L_PS_KM], q[L_PS_ETA], q[L_PS_J],
                                q[L_PS_B], q[L_PS_RATIO])
    kpx, kdx, kpt, kdt, umax, tau = p[P_X_KP], p[P_X_KD], p[P_TH_KP], p[P_TH_KD], p[P_U_MAX], p[P_TAU_LAG]
    kpp, kdp = q[L_PS_KP], q[L_PS_KD]
    xmin, xmax, ymin, ymax = p[P_X_MIN], p[P_X_MAX], q[L_Y_MIN], q[L_Y_MAX]
    fc, zm, ha, hb, hc = p[P_FORCE_CONSTANT], p[P_MAGNET_Z], p[P_HALF_X], p[P_HALF_Y], p[P_HALF_Z]
    wall, beta0, dmin, nu, mu = p[P_WALL_Z], p[P_DRAG_BETA0], p[P_DRAG_MIN_GAP], p[P_FLUID_VELOCITY], p[P_DRAG_MU]
    nflow, uref, epsu, rhof = p[P_FLOW_INDEX], p[P_U_REF], p[P_EPS_U], p[P_FLUID_DENSITY]
    weight, kc, cc, el = p[P_WEIGHT], p[P_K_C], p[P_C_C], p[P_EL_CONST]
    inertia, ks, kd, b1n, b3n, kr0, gamma = p[P_INERTIA], p[P_K_S], p[P_K_D], p[P_B1N], p[P_B3N], p[P_K_R0], p[P_GAMMA]
    muw, tol = q[L_SIDE_MU], q[L_SIDE_TOL]
    lim = half - r  # the MO centre's largest distance from the centreline
    cell = LUMEN_NO_CELL
    ps_c = math.nan
    cps = 1.0
    sps = 0.0
    setpath = k_new > 0 or alpha < 1.0
    if not setpath:
        xm_ref, ym_ref, ps_ref, th_ref = xm_new, ym_new, ps_new, th_new
    seg, lam, ccx, ccy, tfx, tfy = closest_on_centreline(lp, lt, mpts, seg, x, y)
    # the closest point is refreshed only when the MO may have come within the contact band since the last
    # refresh (h (|x'| + |y'|) per substep bounds its displacement) or the fluid flows along the tangent
    room = lim - tol - _norm(x - ccx, y - ccy)
    travel = 0.0
    fresh = nu != 0.0
    for k in range(n_sub):
        # 1. drives -> magnet pose
        if setpath:
            late = k >= k_new
            xm_cmd = xm_new if late else xm_old
            ym_cmd = ym_new if late else ym_old
            ps_cmd = ps_new if late else ps_old
            th_cmd = th_new if late else th_old
            if alpha >= 1.0:
                xm_ref, ym_ref, ps_ref, th_ref = xm_cmd, ym_cmd, ps_cmd, th_cmd
            else:
                xm_ref += alpha * (xm_cmd - xm_ref)
                ym_ref += alpha * (ym_cmd - ym_ref)
                ps_ref += alpha * (ps_cmd - ps_ref)
                th_ref += alpha * (th_cmd - th_ref)
        if dc:
            u1 = position_controller(xm_ref, xm, xmd, kpx, kdx, umax)
            xm, xmd, ix = dc_motor_advance(xm, xmd, ix, u1, h, cx_)
            u3 = position_controller(ym_ref, ym, ymd, kpx, kdx, umax)
            ym, ymd, iy = dc_motor_advance(ym, ymd, iy, u3, h, cx_)
            u4 = position_controller(ps_ref, ps, psd, kpp, kdp, umax)
            ps, psd, ips = dc_motor_advance(ps, psd, ips, u4, h, cp_)
            u2 = position_controller(th_ref, th, thd, kpt, kdt, umax)
            th, thd, ith = dc_motor_advance(th, thd, ith, u2, h, ct_)
        else:
            xm, xmd, ix = lag_step(xm, xm_ref, h, tau)
            ym, ymd, iy = lag_step(ym, ym_ref, h, tau)
            ps, psd, ips = lag_step(ps, ps_ref, h, tau)
            th, thd, ith = lag_step(th, th_ref, h, tau)
        if xm > xmax:  # end stops of the linear stages (psi: none, a multi-turn yaw)
            xm = xmax
            xmd = min(xmd, 0.0)
        elif xm < xmin:
            xm = xmin
            xmd = max(xmd, 0.0)
        if ym > ymax:
            ym = ymax
            ymd = min(ymd, 0.0)
        elif ym < ymin:
            ym = ymin
            ymd = max(ymd, 0.0)
        # 2. magnetic force at the MO
        if table:  # lumen_table_world_cached, with cos and sin of psi kept while the yaw does not move
            if ps != ps_c:
                ps_c = ps
                cps = math.cos(ps)
                sps = math.sin(ps)
            dx = x - xm
            dy = y - ym
            gu, gv, gz, cell = lumen_table_lookup_cached(tdata, tmeta, cell, cps * dx + sps * dy, cps * dy - sps * dx,
                                                         th)
            gx = cps * gu - sps * gv
            gy = sps * gu + cps * gv
        else:
            gx, gy, gz = lumen_half_grad_h2(x - xm, y - ym, z - zm, ps, th, ha, hb, hc)
        fmx = fc * gx
        fmy = fc * gy
        fmz = fc * gz
        # 3. drag: the fluid flows along the centreline's tangent
        gap = z - r - wall
        beta = wall_factor(gap, beta0, dmin)
        ux = xd - nu * tfx
        uy = yd - nu * tfy
        c_lin = drag_coefficient(_norm(ux, uy), mu, beta, law, shear, nflow, uref, epsu, rhof, r)
        fdx = -c_lin * ux
        fdy = -c_lin * uy
        c_rot = drag_coefficient(_norm(r * phxd, r * phyd), mu, beta, law, shear, nflow, uref, epsu, rhof, r)
        tdx = -(4.0 / 3.0) * c_rot * r * r * phxd
        tdy = -(4.0 / 3.0) * c_rot * r * r * phyd
        # 4. floor normal reaction
        f_el = 0.0
        if electro:
            g_el = max(gap, dmin)
            f_el = el / (g_el * g_el)
        if constraint:
            n = normal_constraint(fmz - f_el, weight, 0.0)
        else:
            f_dz = -mu * (1.0 + r / max(gap, dmin)) * zd
            z, zd, n = kelvin_voigt_step(z, zd, fmz - f_el + f_dz - weight, m, kc, cc, wall + r, h)
        # 5. side wall, touching: the reaction that keeps the outward speed at 0 after the step (velocity-level
        # complementarity: N_side >= 0, v_n+ <= 0, one of them 0), from the outward force and speed
        fax = fmx + fdx
        fay = fmy + fdy
        n_pre = 0.0
        if travel >= room:  # the closest point is fresh here (travel was reset to 0 at the refresh)
            dist, cross, nx, ny = _wall_normal(x, y, ccx, ccy, tfx, tfy)
        else:
            dist = 0.0
        if dist >= lim - tol:
            meff = m + inertia / (r * r) if regime == _c.ROLL else m
            nw = fax * nx + fay * ny + meff * (xd * nx + yd * ny) / h
            if nw > 0.0:
                n_pre = nw
                fax -= nw * nx
                fay -= nw * ny
        # 6. friction, rolling resistance, regime; integrator
        x, y, xd, yd, phx, phy, phxd, phyd, regime, ffx, ffy = mo_tangential_step_2d(
            x, y, xd, yd, phx, phy, phxd, phyd, regime, fax, fay, tdx, tdy, n, m, inertia, r, ks, kd, b1n, b3n,
            kr0, gamma, h)
        # 7. side wall: no penetration (projection, perfectly inelastic), Coulomb friction along it
        nside = n_pre
        fsw = 0.0
        travel += h * (abs(xd) + abs(yd))
        if n_pre > 0.0 or travel >= room or fresh:
            seg, lam, ccx, ccy, tfx, tfy = closest_on_centreline(lp, lt, mpts, seg, x, y)
            dfree = _norm(x - ccx, y - ccy)
            room = lim - tol - dfree
            travel = 0.0
        else:
            dfree = 0.0
        if n_pre > 0.0 or dfree > lim:
            dist, cross, nx, ny = _wall_normal(x, y, ccx, ccy, tfx, tfy)
            rolling = regime == _c.ROLL
            meff = m + inertia / (r * r) if rolling else m
            if dist > lim:
                x = ccx + lim * nx
                y = ccy + lim * ny
                vn = xd * nx + yd * ny
                if vn > 0.0:
                    xd -= vn * nx
                    yd -= vn * ny
                    nside += meff * vn / h
            if nside > 0.0 and muw > 0.0:
                wx = -ny
                wy = nx
                vt = xd * wx + yd * wy
                dv = min(abs(vt), h * muw * nside / meff)
                sv = _sgn(vt)
                xd -= sv * dv * wx
                yd -= sv * dv * wy
                x -= h * sv * dv * wx
                y -= h * sv * dv * wy
                fsw = -sv * dv * meff / h
            if rolling:
                phx += h * (xd / r - phxd)
                phy += h * (yd / r - phyd)
                phxd = xd / r
                phyd = yd / r
                if xd == 0.0 and yd == 0.0:
                    regime = _c.REST
            seg, lam, ccx, ccy, tfx, tfy = closest_on_centreline(lp, lt, mpts, seg, x, y)
            room = lim - tol - _norm(x - ccx, y - ccy)
        t += h
        # 8. metric integrals (right-rectangle rule on the substep grid)
        qq = (k + 1) * inv_n
        xr = xa + qq * (gbx + qq * (gcx + qq * gdx))
        yr = ya + qq * (gby + qq * (gcy + qq * gdy))
        ex_ = xr - x
        ey_ = yr - y
        e2 += (ex_ * ex_ + ey_ * ey_) * h
        ea = _norm(ex_, ey_)
        if ea > emax:
            emax = ea
        n2 += n * n * h
        if n > nmax:
            nmax = n
        if n > n_lim:
            nover += h
            nexc += (n - n_lim) * h
        ns2 += nside * nside * h
        if nside > nsmax:
            nsmax = nside
        if nside > 0.0:
            stime += h
        if regime == _c.REST:
            rest += h
    seg, lam, ccx, ccy, tfx, tfy = closest_on_centreline(lp, lt, mpts, seg, x, y)
    dist, cross, nx, ny = _wall_normal(x, y, ccx, ccy, tfx, tfy)
    state[i, S_X] = _flush(x)
    state[i, S_Y] = _flush(y)
    state[i, S_X_DOT] = _flush(xd)
    state[i, S_Y_DOT] = _flush(yd)
    state[i, S_Z] = _flush(z)
    state[i, S_Z_DOT] = _flush(zd)
    state[i, S_PHI_X] = _flush(phx)
    state[i, S_PHI_Y] = _flush(phy)
    state[i, S_PHI_X_DOT] = _flush(phxd)
    state[i, S_PHI_Y_DOT] = _flush(phyd)
    state[i, S_X_M] = _flush(xm)
    state[i, S_X_M_DOT] = _flush(xmd)
    state[i, S_I_X] = _flush(ix)
    state[i, S_Y_M] = _flush(ym)
    state[i, S_Y_M_DOT] = _flush(ymd)
    state[i, S_I_Y] = _flush(iy)
    state[i, S_PSI] = _flush(ps)
    state[i, S_PSI_DOT] = _flush(psd)
    state[i, S_I_PSI] = _flush(ips)
    state[i, S_THETA_M] = _flush(th)
    state[i, S_THETA_M_DOT] = _flush(thd)
    state[i, S_I_THETA] = _flush(ith)
    state[i, S_REGIME] = regime
    state[i, S_T] = t
    state[i, S_SEG] = seg
    state[i, S_X_M_REF_PREV] = xm_new
    state[i, S_Y_M_REF_PREV] = ym_new
    state[i, S_PSI_REF_PREV] = ps_new
    state[i, S_THETA_REF_PREV] = th_new
    state[i, S_X_M_REF_F] = xm_ref
    state[i, S_Y_M_REF_F] = ym_ref
    state[i, S_PSI_REF_F] = ps_ref
    state[i, S_THETA_REF_F] = th_ref
    d = diag[i]
    d[D_E2_INT] = e2
    d[D_E_MAX] = emax
    d[D_N2_INT] = n2
    d[D_N_MAX] = nmax
    d[D_N_OVER_TIME] = nover
    d[D_N_EXCESS_INT] = nexc
    d[D_N_SIDE2_INT] = ns2
    d[D_N_SIDE_MAX] = nsmax
    d[D_SIDE_TIME] = stime
    d[D_N] = n
    d[D_N_SIDE] = nside
    d[D_F_MX] = fmx
    d[D_F_MY] = fmy
    d[D_F_MZ] = fmz
    d[D_F_FRX] = ffx
    d[D_F_FRY] = ffy
    d[D_F_SIDE_FR] = fsw
    d[D_REGIME] = regime
    d[D_REST_TIME] = rest
    d[D_X_REF] = xr
    d[D_Y_REF] = yr
    d[D_ALONG] = (seg + lam) * ds_of(lp, seg)
    d[D_CROSS] = cross


@nb.njit(cache=True, fastmath=_FM, inline="always")
def ds_of(pts, k):
    """The chord length of segment k (the arc-length step of a uniformly sampled centreline)."""
    return math.sqrt((pts[k + 1, 0] - pts[k, 0]) ** 2 + (pts[k + 1, 1] - pts[k, 1]) ** 2)


@nb.njit(cache=True, fastmath=_FM)
def _lumen_one(i, state, cmd, prm, lprm, ref, tdata, tmeta, pts, tans, npts, hw, diag, n_sub, h):
    p = prm[i]
    dc = p[P_DRIVE_MODEL] == DRIVE_DC
    table = p[P_FORCE_MODEL] == FORCE_TABLE
    constraint = p[P_CONTACT_MODEL] == CONTACT_CONSTRAINT
    law = int(p[P_DRAG_LAW])
    shear = p[P_SHEAR] != 0.0
    electro = p[P_EL_CONST] != 0.0
    if dc and table and constraint and law == DRAG_LINEAR and not shear and not electro:
        _lumen_model(i, state, cmd, prm, lprm, ref, tdata, tmeta, pts, tans, npts, hw, diag, n_sub, h, True,
                     True, True, DRAG_LINEAR, False, False)
    else:
        _lumen_model(i, state, cmd, prm, lprm, ref, tdata, tmeta, pts, tans, npts, hw, diag, n_sub, h, dc,
                     table, constraint, law, shear, electro)


@nb.njit(cache=True, fastmath=_FM)
def _lumen_serial(state, cmd, prm, lprm, ref, tdata, tmeta, pts, tans, npts, hw, diag, n_sub, h):
    for i in range(state.shape[0]):
        _lumen_one(i, state, cmd, prm, lprm, ref, tdata, tmeta, pts, tans, npts, hw, diag, n_sub, h)


@nb.njit(cache=True, fastmath=_FM, parallel=True)
def _lumen_parallel(state, cmd, prm, lprm, ref, tdata, tmeta, pts, tans, npts, hw, diag, n_sub, h):
    for j in nb.prange(state.shape[0]):
        i = np.int64(j)  # prange's index may be unsigned; mixed with int64 numba would type it float
        _lumen_one(i, state, cmd, prm, lprm, ref, tdata, tmeta, pts, tans, npts, hw, diag, n_sub, h)


PARALLEL_THRESHOLD = 64  # as plant.py's

_NO_TABLE = (np.zeros((2, 2, 2, 3), dtype=np.float32), np.zeros(10))  # the exact force model's placeholder
for _a in _NO_TABLE:
    _a.setflags(write=False)  # the table's array type: one compiled kernel for both force models


def force_arrays(params: PlantParams):
    """(data, meta) of the lumen force table for ``params``' geometry (numerics.force_model "table"), else a
    placeholder the exact model never reads."""
    if params.numerics.force_model != "table":
        return _NO_TABLE
    tab = lumen_force_table(params)
    return tab.data, tab.meta


def advance(state, command, packed, lpacked, reference, tables, lumen: LumenBatch, substeps: int,
            substep: float, diag) -> None:
    """In-place form of ``lumen_plant_step`` for an env's hot path: overwrites ``state`` and ``diag``.

    Arrays C-contiguous float64 with the batch first, ``tables`` = ``force_arrays(params)``; no checks here."""
    fn = _lumen_parallel if state.shape[0] >= PARALLEL_THRESHOLD else _lumen_serial
    fn(state, command, packed, lpacked, reference, tables[0], tables[1], lumen.points, lumen.tangents,
       lumen.n_points, lumen.half_width, diag, substeps, substep)


# ---------------------------------------------------------------------------------------------- public API
def initial_state(params: LumenPlantParams | PlantParams, n: int = 1, xy0=(0.0, 0.0), magnet0=(0.0, 0.0, 0.0, 0.0)
                  ) -> np.ndarray:
    """(n, len(STATE_FIELDS)): MO at rest on the floor at xy0, magnet at pose magnet0 = (x_m, y_m, psi, theta)
    with the drives having held it (setpoints = pose), t = 0, no closest segment yet."""
    pp = params.plant if isinstance(params, LumenPlantParams) else params
    s = np.zeros((n, len(STATE_FIELDS)))
    s[:, S_X], s[:, S_Y] = xy0[0], xy0[1]
    s[:, S_Z] = pp.contact.wall_z + pp.mo.radius
    s[:, S_REGIME] = _c.REST
    s[:, S_SEG] = NO_SEG
    for col, ref, v in zip((S_X_M, S_Y_M, S_PSI, S_THETA_M), (S_X_M_REF_PREV, S_Y_M_REF_PREV, S_PSI_REF_PREV,
                                                            S_THETA_REF_PREV), magnet0):
        s[:, col] = v
        s[:, ref] = s[:, ref + 4] = v  # *_prev and *_f
    return s


def reference_hold(n: int, x: float, y: float) -> np.ndarray:
    """(n, len(REFERENCE_FIELDS)): a reference point resting at (x, y)."""
    r = np.zeros((n, len(REFERENCE_FIELDS)))
    r[:, 0] = r[:, 4] = x
    r[:, 1] = r[:, 5] = y
    return r


def pack_lumen_batch(params: LumenPlantParams | Sequence[LumenPlantParams], n_limit: float = DEFAULT_N_LIMIT):
    """(packed (N, len(PARAM_FIELDS)), lpacked (N, len(LPARAM_FIELDS))) for a sequence sharing geometry and
    clock (plant.check_shared)."""
    plist = [params] if isinstance(params, LumenPlantParams) else list(params)
    if not plist or not all(isinstance(p, LumenPlantParams) for p in plist):
        raise UserInputError("params must be a LumenPlantParams or a sequence of them")
    check_shared([p.plant for p in plist])
    return (np.stack([pack_params(p.plant, n_limit) for p in plist]),
            np.stack([pack_lumen_params(p) for p in plist]))


def _rows(a, n, cols, what):
    arr = np.array(a, dtype=np.float64, ndmin=2, order="C", copy=True)
    if arr.shape[0] == 1 and n > 1:
        arr = np.repeat(arr, n, axis=0)
    if arr.shape != (n, cols) or not np.all(np.isfinite(arr)):
        raise UserInputError(f"{what} must be finite with shape ({n}, {cols}), got shape {np.shape(a)}")
    return arr


def lumen_plant_step(state, command, params: LumenPlantParams | Sequence[LumenPlantParams],
                     lumen: Lumen | Sequence[Lumen] | LumenBatch, reference=None):
    """Advance a batch of 2-D plants by one control period; pure (inputs are not modified).

    Args:
        state: (N, len(STATE_FIELDS)) or (len(STATE_FIELDS),); see ``initial_state``.
        command: (N, 4) or (4,) setpoints (x_m_ref [m], y_m_ref [m], psi_ref [rad], theta_ref [rad]).
        params: a ``LumenPlantParams`` (shared) or a sequence of N of them (sharing geometry and clock).
        lumen: one ``Lumen`` for every env, or one per env (a sequence or a ``LumenBatch`` of N).
        reference: optional (N, len(REFERENCE_FIELDS)) (point and velocity at the frame's start and end) for
            the error integrals; the origin by default.

    Returns ``(new_state, diag)``, diag (N, len(DIAG_FIELDS)).
    """
    st = np.array(state, dtype=np.float64, ndmin=2, order="C", copy=True)
    n = st.shape[0]
    if st.shape[1] != len(STATE_FIELDS):
        raise UserInputError(f"state must have {len(STATE_FIELDS)} columns {STATE_FIELDS}, got {st.shape}")
    if not np.all(np.isfinite(st)):
        raise UserInputError("state must be finite (lumen_plant.initial_state builds one)")
    cmd = _rows(command, n, 4, "command (x_m_ref [m], y_m_ref [m], psi_ref [rad], theta_ref [rad])")
    packed, lpacked = pack_lumen_batch(params)
    if packed.shape[0] == 1 and n > 1:
        packed, lpacked = np.repeat(packed, n, axis=0), np.repeat(lpacked, n, axis=0)
    if packed.shape[0] != n:
        raise UserInputError(f"{packed.shape[0]} parameter sets for {n} states")
    lb = lumen if isinstance(lumen, LumenBatch) else LumenBatch.of(lumen)
    if lb.points.shape[0] not in (1, n):
        raise UserInputError(f"{lb.points.shape[0]} lumens for {n} states: give one or one per state")
    p0 = params if isinstance(params, LumenPlantParams) else params[0]
    r = p0.plant.mo.radius
    if np.any(lb.half_width <= r):
        raise UserInputError(f"lumen half-width {lb.half_width.min()} m is not above the MO radius {r} m")
    ref = np.zeros((n, len(REFERENCE_FIELDS))) if reference is None else _rows(
        reference, n, len(REFERENCE_FIELDS), "reference " + str(REFERENCE_FIELDS))
    diag = np.zeros((n, len(DIAG_FIELDS)))
    pp = p0.plant
    advance(st, cmd, packed, lpacked, ref, force_arrays(pp), lb, pp.substeps, pp.substep, diag)
    return st, diag

