"""Immutable SI-unit parameters of the plant.

Every field carries its unit and its source in ``dataclasses.fields(...)[i].metadata``:

* ``paper T1`` / ``paper T3`` -- Table 1 / Table 3 of Guerra et al. (2026);
* ``std: ...`` -- a textbook or literature value;
* ``reconstructed: ...`` -- not recoverable from the paper; the reason is given (see ``docs/model.md`` §2, §4).

Only primitives are stored. Derived quantities (volume, inertia, net weight, effective susceptibility,
viscosity, substep, ...) are properties, so they can never disagree with the primitives they come from.
Angles are radians, lengths metres, forces newtons.

Two profiles are built in (docs/model.md §0): ``"P"`` (paper-faithful, the default) and ``"R"`` (physically
consistent, forces about 100x larger).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Any

MU0 = 4e-7 * math.pi  # vacuum permeability used everywhere (docs/model.md §1.3 note ii)
G0 = 9.81  # m/s^2, std
MAX_LATENCY_FRAMES = 300  # camera latency cap (10 s at 30 Hz): bounds the env's camera buffer


def _p(default: Any, unit: str, source: str, doc: str = "") -> Any:
    return field(default=default, metadata={"unit": unit, "source": source, "doc": doc})


class UserInputError(ValueError):
    """Bad input from a user (a value, a config, a file, an argument): the message names the problem and
    the fix. The command line prints these as one line; any other exception is a bug and shows its traceback."""


class ParameterError(UserInputError):
    """A parameter value is non-physical or inconsistent; the message names it and the fix."""


def _positive(obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            unit = obj.__dataclass_fields__[n].metadata.get("unit", "")
            raise ParameterError(
                f"{type(obj).__name__}.{n} = {v!r} {unit}: must be a finite number > 0"
            )


def _nonnegative(obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            unit = obj.__dataclass_fields__[n].metadata.get("unit", "")
            raise ParameterError(
                f"{type(obj).__name__}.{n} = {v!r} {unit}: must be a finite number >= 0"
            )


def _at_least(obj: Any, name: str, low: float, why: str) -> None:
    """A physical lower bound: positive values far below it are not a plant of this kind, and their
    products (V M^2, m r^2, v*^2, ...) underflow to 0 in the kernels, which then divide by zero."""
    v = getattr(obj, name)
    if v < low:
        unit = obj.__dataclass_fields__[name].metadata.get("unit", "")
        unit = "" if unit == "-" else f" {unit}"
        raise ParameterError(f"{type(obj).__name__}.{name} = {v!r}{unit}: must be >= {low:g}{unit}: {why}")


def _choice(obj: Any, name: str, options: tuple[str, ...]) -> None:
    v = getattr(obj, name)
    if v not in options:
        raise ParameterError(f"{type(obj).__name__}.{name} = {v!r}: must be one of {options}")


@dataclass(frozen=True)
class MagnetParams:
    """The cubic permanent magnet and its fixed offsets from the MO (docs/model.md §1.1, §1.3)."""

    side_x: float = _p(0.02, "m", "paper T3", "full edge length along the magnet's x")
    side_y: float = _p(0.02, "m", "paper T3", "full edge length along the magnet's y")
    side_z: float = _p(0.02, "m", "paper T3", "full edge length along the magnet's z (magnetisation axis)")
    magnetization: float = _p(
        0.6e5, "A/m", "paper T3",
        "uniform magnetisation M along the magnet's z; polarisation J = mu0*M (C10: weak, but it is what "
        "gives the paper's micro-newton forces)")
    depth: float = _p(
        0.0225, "m", "reconstructed: docs/model.md §3.2, gives the paper's uN force scale",
        "vertical distance d from the magnet centre up to the MO centre in contact")
    y_offset: float = _p(0.0, "m", "reconstructed: planar model needs F_y = 0 (docs/model.md §1.4)",
                         "lateral offset y_0 of the magnet centre")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _positive(self, "side_x", "side_y", "side_z", "magnetization", "depth")
        for n in ("side_x", "side_y", "side_z"):
            _at_least(self, n, 1e-4, "not a drive magnet (the paper's: 0.02 m; far below, its field at the MO "
                                     "underflows to 0 and the MO silently feels no force); give the full edge "
                                     "length in metres")
        _at_least(self, "magnetization", 1e3, "weaker than any permanent magnet (the paper's weak one: 6e4 A/m, "
                                              "ferrite ~3e5, NdFeB ~1e6); give M in A/m (J = mu0 M: 1 T is "
                                              "7.96e5 A/m)")
        if not math.isfinite(self.y_offset):
            raise ParameterError(f"MagnetParams.y_offset = {self.y_offset!r} m: must be finite")
        if self.magnetization > 3e6:
            raise ParameterError(
                f"MagnetParams.magnetization = {self.magnetization:g} A/m exceeds any permanent magnet "
                "(NdFeB ~1e6 A/m): did you pass the polarisation in mT or T?")
        if self.depth <= self.side_z / 2:
            raise ParameterError(
                f"MagnetParams.depth = {self.depth} m puts the MO inside the magnet (half side "
                f"{self.side_z / 2} m): depth is the magnet-centre to MO-centre distance")

    @property
    def polarization(self) -> float:
        """J = mu0 M (T), magpylib's input."""
        return MU0 * self.magnetization


@dataclass(frozen=True)
class MOParams:
    """The soft magnetic sphere (docs/model.md §1.4, §1.10, C1, C2)."""

    radius: float = _p(1.0e-3, "m", "paper T3")
    mass: float = _p(
        1.05e-8, "kg", "paper T3 (C1: implies 2.5 kg/m^3; used for inertia only in Profile P)")
    density: float = _p(
        2506.0, "kg/m^3", "reconstructed: C1, 1.05e-5 kg / 4.19e-9 m^3",
        "mean density used for gravity-buoyancy (never m/V, see C2)")
    susceptibility: float = _p(0.1, "-", "paper T3", "volume susceptibility chi")
    demagnetization: bool = _p(
        False, "-", "std: sphere demag factor 1/3; off by default to stay paper-faithful (§1.4)",
        "use chi_e = chi/(1 + chi/3)")
    charge: float = _p(0.0, "C", "paper Eq. 7: electrostatics estimated at 1e-12-1e-13 N and excluded; "
                       "a switch with q_e = 0 by default (docs/model.md §1.9)")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _positive(self, "radius", "mass", "density", "susceptibility")
        _at_least(self, "radius", 1e-6, "not a sphere this model drags (the paper's: 1e-3 m); give metres")
        _at_least(self, "mass", 1e-20, "1000 times below a 1 um sphere of the paper's implied 2.5 kg/m^3 (C1); "
                                       "give kilograms")
        _at_least(self, "susceptibility", 1e-6, "weaker than any paramagnet (aluminium: 2e-5; the paper's MO: "
                                                "0.1): the magnet would exert no force; give the volume "
                                                "susceptibility (SI, dimensionless)")
        if not math.isfinite(self.charge):
            raise ParameterError(f"MOParams.charge = {self.charge!r} C: must be finite")
        if self.radius > 0.01:
            raise ParameterError(
                f"MOParams.radius = {self.radius} m is larger than the channel: did you pass mm?")

    @property
    def volume(self) -> float:
        return 4.0 / 3.0 * math.pi * self.radius**3

    @property
    def inertia(self) -> float:
        """J = (2/5) m r^2 (homogeneous sphere, paper)."""
        return 0.4 * self.mass * self.radius**2

    @property
    def chi_effective(self) -> float:
        chi = self.susceptibility
        return chi / (1.0 + chi / 3.0) if self.demagnetization else chi


@dataclass(frozen=True)
class FluidParams:
    """Fluid and drag (docs/model.md §1.5, C6, C16)."""

    density: float = _p(1000.0, "kg/m^3", "reconstructed: water-like bench fluid (1060 for blood)")
    drag_coefficient: float = _p(
        1.0e-8, "kg/s", "paper T1/T3 mu_F (C6: implies a viscosity below air's)",
        "Stokes coefficient mu_F = 6 pi mu r of the free sphere; the viscosity is derived from it")
    wall_factor: float = _p(1.0, "-", "reconstructed: beta0 (Profile P: mu_F already contains it)",
                            "drag multiplier beta0 in contact")
    min_gap: float = _p(5e-6, "m", "reconstructed: roughness-limited gap delta_min")
    velocity: float = _p(0.0, "m/s", "paper: quiescent bench", "axial fluid velocity nu_f")
    drag_law: str = _p("linear", "-", "reconstructed: 'linear' (Re << 1, Profile P) or "
                       "'schiller_naumann' (C_d(Re) correction, Profile R)")
    shear_thinning: bool = _p(False, "-", "paper Sec. 3.3 (surrogate reconstructed)")
    flow_index: float = _p(0.75, "-", "reconstructed: power-law n of blood fits (0.7-0.8)")
    reference_speed: float = _p(1e-3, "m/s", "reconstructed: u_ref of the surrogate")
    speed_regularization: float = _p(1e-4, "m/s", "reconstructed: eps_u keeps mu_eff finite at u = 0")
    permittivity: float = _p(80.0, "-", "std: relative permittivity of water (electrostatic option only)")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _positive(self, "density", "wall_factor", "min_gap", "flow_index", "reference_speed",
                  "speed_regularization", "permittivity")
        _nonnegative(self, "drag_coefficient")
        _at_least(self, "permittivity", 1.0, "a relative permittivity is at least 1 (vacuum; water: 80): "
                                             "give it relative to eps0, not in F/m")
        _choice(self, "drag_law", ("linear", "schiller_naumann"))
        if not math.isfinite(self.velocity):
            raise ParameterError(f"FluidParams.velocity = {self.velocity!r} m/s: must be finite")


@dataclass(frozen=True)
class ContactParams:
    """Wall contact, dry friction and rolling resistance (docs/model.md §1.6-1.8, §1.11, C5, C14, C15)."""

    model: str = _p("constraint", "-", "reconstructed: 'constraint' (z held on the wall, N from the "
                    "vertical balance) or 'kelvin_voigt' (paper Eq. 9, integrated implicitly)")
    stiffness: float = _p(28.0, "N/m", "reconstructed: linearised Hertz, E = 1 MPa, N0 = 2 uN (§1.11)")
    damping: float = _p(1.1e-3, "N s/m", "reconstructed: critical damping 2 sqrt(k_c m)")
    static_friction: float = _p(0.25, "-", "paper T3 k_frS")
    dynamic_friction: float = _p(0.15, "-", "paper T1/T3 k_frD; F0 = k_frD N (C15)")
    stribeck_depth: float = _p(0.2, "-", "reconstructed: dip delta_S of the cubic law (b1, b3 missing)")
    stribeck_speed: float = _p(5e-3, "m/s", "reconstructed: speed v* of the friction minimum")
    rolling_k0: float = _p(1.1e-4, "m", "paper T3 k_r0")
    rolling_gamma: float = _p(
        51.0, "m/N", "paper T3 prints 5.1e-5 m/N; read per uN (C5) so that the load dependence is visible",
        "k_r = k_r0 + gamma N")
    wall_z: float = _p(0.0, "m", "paper: wall at constant z")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _choice(self, "model", ("constraint", "kelvin_voigt"))
        _positive(self, "stiffness", "damping", "static_friction", "stribeck_speed")
        _nonnegative(self, "dynamic_friction", "rolling_k0", "rolling_gamma")
        _at_least(self, "stribeck_speed", 1e-6, "the speed of the friction minimum is of order mm/s (default "
                                                "5e-3 m/s), and b3 ~ 1 / v*^2; give m/s")
        if not 0 <= self.stribeck_depth < 1:
            raise ParameterError(
                f"ContactParams.stribeck_depth = {self.stribeck_depth}: must be in [0, 1) so that the "
                "sliding friction stays positive")
        if self.dynamic_friction > self.static_friction:
            raise ParameterError(
                f"ContactParams.dynamic_friction = {self.dynamic_friction} exceeds static_friction = "
                f"{self.static_friction}: the paper requires F0 < k_frS N")

    @property
    def stribeck_b1_per_newton(self) -> float:
        """b1 / N = 1.5 delta_S k_frD / v*  (s/m), docs/model.md §1.6."""
        return 1.5 * self.stribeck_depth * self.dynamic_friction / self.stribeck_speed

    @property
    def stribeck_b3_per_newton(self) -> float:
        """b3 / N = b1 / (3 v*^2)  (s^3/m^3)."""
        return self.stribeck_b1_per_newton / (3.0 * self.stribeck_speed**2)


@dataclass(frozen=True)
class DriveParams:
    """The two magnet drives (paper Eq. 10, Table 3; missing mechanics reconstructed, docs/model.md §1.12)."""

    model: str = _p("dc", "-", "'dc' (Eq. 10 DC motors with inductance under PD position control) or "
                    "'lag' (first-order lag with per-step gain couple_c, C18)")
    torque_constant_x: float = _p(0.21, "N m/A", "paper T3 k_m1")
    torque_constant_theta: float = _p(0.16, "N m/A", "paper T3 k_m2")
    backemf_x: float = _p(0.20, "V s/rad", "paper T3 k_e1")
    backemf_theta: float = _p(0.15, "V s/rad", "paper T3 k_e2")
    efficiency_x: float = _p(0.9, "-", "paper T3")
    efficiency_theta: float = _p(0.9, "-", "paper T3")
    inductance_x: float = _p(6.8e-3, "H", "paper T3 L_a1")
    inductance_theta: float = _p(4.5e-3, "H", "paper T3 L_a2")
    resistance_x: float = _p(1.2, "ohm", "paper T3 R_a1")
    resistance_theta: float = _p(0.8, "ohm", "paper T3 R_a2")
    carriage_mass: float = _p(0.5, "kg", "reconstructed: magnet + rotary stage + bracket")
    transmission: float = _p(1.0e-3, "m/rad", "reconstructed: rho_x, 24 V gives ~0.12 m/s")
    rotor_inertia_x: float = _p(3e-5, "kg m^2", "reconstructed: rotor + reducer")
    viscous_x: float = _p(1e-5, "N m s/rad", "reconstructed")
    gear_ratio_theta: float = _p(20.0, "-", "reconstructed: max tilt rate ~8 rad/s at 24 V")
    rotor_inertia_theta: float = _p(1e-5, "kg m^2", "reconstructed")
    holder_inertia: float = _p(2e-5, "kg m^2", "reconstructed")
    viscous_theta: float = _p(1e-5, "N m s/rad", "reconstructed")
    voltage_limit: float = _p(24.0, "V", "reconstructed")
    kp_x: float = _p(1e4, "V/m", "reconstructed: closed-loop time constant ~20 ms")
    kd_x: float = _p(0.0, "V s/m", "reconstructed: back-EMF damping suffices")
    kp_theta: float = _p(60.0, "V/rad", "reconstructed: closed-loop time constant ~50 ms")
    kd_theta: float = _p(0.0, "V s/rad", "reconstructed")
    x_min: float = _p(-0.06, "m", "reconstructed: simulation travel (paper bench: +-18 mm)")
    x_max: float = _p(0.06, "m", "reconstructed")
    setpoint_bandwidth: float = _p(math.inf, "Hz", "reconstructed: the rig's drives are not described; a first-"
                                   "order low-pass of the setpoints before the position controllers models a "
                                   "drive (or its motion controller) slower than its motor; inf = none")
    couple_c: float = _p(0.3, "-", "paper T1 'electromechanical coupling' read as a per-step lag gain (C18)")
    couple_period: float = _p(0.01, "s", "paper T1 step the lag gain couple_c refers to")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _choice(self, "model", ("dc", "lag"))
        _positive(self, "torque_constant_x", "torque_constant_theta", "backemf_x", "backemf_theta",
                  "efficiency_x", "efficiency_theta", "inductance_x", "inductance_theta",
                  "resistance_x", "resistance_theta", "carriage_mass", "transmission",
                  "rotor_inertia_x", "gear_ratio_theta", "rotor_inertia_theta", "holder_inertia",
                  "voltage_limit", "kp_x", "kp_theta", "couple_period")
        _nonnegative(self, "viscous_x", "viscous_theta", "kd_x", "kd_theta")
        if self.efficiency_x > 1 or self.efficiency_theta > 1:
            raise ParameterError("DriveParams.efficiency_*: must be <= 1 (a fraction, not a percentage)")
        if not 0 < self.couple_c < 1:
            raise ParameterError(f"DriveParams.couple_c = {self.couple_c}: must be in (0, 1)")
        _at_least(self, "couple_c", 1e-6, "a lag of time constant couple_period / couple_c (> 10^4 s at the "
                                          "paper's 0.01 s), so the drive would never move: give the per-step "
                                          "gain in (0, 1) (the paper's: 0.3)")
        _at_least(self, "gear_ratio_theta", 1e-2, "a 100:1 step-up; the tilt drive's inertia J_h / i^2 grows "
                                                  "without bound: give the reduction ratio (default 20)")
        if not (isinstance(self.setpoint_bandwidth, (int, float)) and self.setpoint_bandwidth > 0
                and not math.isnan(self.setpoint_bandwidth)):
            raise ParameterError(f"DriveParams.setpoint_bandwidth = {self.setpoint_bandwidth!r} Hz: must be > 0 "
                                 "(inf: no filter)")
        if not self.x_min < self.x_max:
            raise ParameterError(f"DriveParams.x_min = {self.x_min} must be < x_max = {self.x_max}")

    @property
    def inertia_x(self) -> float:
        """Motor-side inertia J_1 = J_r1 + m_c rho_x^2."""
        return self.rotor_inertia_x + self.carriage_mass * self.transmission**2

    @property
    def inertia_theta(self) -> float:
        """Motor-side inertia J_2 = J_r2 + J_h / i^2."""
        return self.rotor_inertia_theta + self.holder_inertia / self.gear_ratio_theta**2

    @property
    def lag_time_constant(self) -> float:
        """tau = -dt / ln(1 - couple_c) of the first-order lag (28 ms for the paper's values)."""
        return -self.couple_period / math.log(1.0 - self.couple_c)


@dataclass(frozen=True)
class SensorParams:
    """Camera and encoders (docs/model.md §1.13)."""

    camera_rate: float = _p(30.0, "Hz", "paper Sec. 2.3 (28-30 Hz); also the control rate")
    position_noise: float = _p(5e-5, "m", "paper T1 sigma_x")
    rotation_noise: float = _p(0.02, "rad", "reconstructed: surface markers")
    latency_frames: int = _p(0, "frames", "reconstructed: the paper mentions a 'small latency'; the camera "
                             "sample the controller sees is this many frames old (0..300)")
    processing_delay: float = _p(0.0, "s", "reconstructed: time from a camera frame to its command reaching the "
                                 "drives (image processing, computation), beyond latency_frames; in [0, 1 frame)")
    encoder_resolution_x: float = _p(0.0, "m", "paper: optical encoders; 0 = exact")
    encoder_resolution_theta: float = _p(0.0, "rad", "paper: optical encoders; 0 = exact")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _positive(self, "camera_rate")
        if self.camera_rate < 1.0:
            raise ParameterError(f"SensorParams.camera_rate = {self.camera_rate} Hz: must be in [1, 1000] Hz (the "
                                 "camera is also the control rate; the paper's runs at 28-30 Hz)")
        _nonnegative(self, "position_noise", "rotation_noise", "encoder_resolution_x",
                     "encoder_resolution_theta", "processing_delay")
        if self.camera_rate > 1000:
            raise ParameterError(f"SensorParams.camera_rate = {self.camera_rate} Hz: a camera, not a servo")
        if isinstance(self.latency_frames, bool) or not isinstance(self.latency_frames, int) or \
                not 0 <= self.latency_frames <= MAX_LATENCY_FRAMES:
            raise ParameterError(f"SensorParams.latency_frames = {self.latency_frames!r} frames: must be an "
                                 f"integer in 0..{MAX_LATENCY_FRAMES}")


@dataclass(frozen=True)
class NumericsParams:
    """Integration and force evaluation (docs/model.md §1.4, §1.15)."""

    max_substep: float = _p(
        2e-4, "s", "measured: docs/model.md §1.15 proposes 1e-4 s; with the implicit drive update the metrics "
        "change < 0.8 % from 2e-4 to 1e-4 s (tests/test_metrics.py), so 2e-4 s halves the cost",
        "upper bound of the physics substep; the substep is control_period / ceil(control_period / max_substep)")
    force_model: str = _p(
        "table", "-", "reconstructed: 'table' (bilinear table over (dx, theta), built once from the closed "
        "form, <1e-4 of full scale) or 'exact' (closed form every substep)")
    table_dx_step: float = _p(1e-4, "m", "docs/model.md §1.4")
    table_dx_half_range: float = _p(0.06, "m", "beyond it the point-dipole far field is used "
                                   "(2 % at the edge; numerics.force_model: exact evaluates the closed form)")
    table_theta_step: float = _p(math.radians(0.5), "rad", "docs/model.md §1.4")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _positive(self, "max_substep", "table_dx_step", "table_dx_half_range", "table_theta_step")
        if self.max_substep < 1e-6:
            raise ParameterError(f"NumericsParams.max_substep = {self.max_substep} s: must be in [1e-6, 2e-3] s")
        if self.table_dx_step < 1e-6 or self.table_theta_step < math.radians(0.01):
            raise ParameterError(f"NumericsParams.table_dx_step = {self.table_dx_step} m / table_theta_step = "
                                 f"{self.table_theta_step} rad: at least 1e-6 m and 1.7e-4 rad (0.01 deg)")
        if self.table_dx_half_range > 0.5:
            raise ParameterError(f"NumericsParams.table_dx_half_range = {self.table_dx_half_range} m: at most 0.5 m")
        cells = (2 * self.table_dx_half_range / self.table_dx_step + 1) * (math.pi / self.table_theta_step + 1)
        if cells > 2e7:
            raise ParameterError(f"force table of {cells:.2g} cells (table_dx_step {self.table_dx_step} m, "
                                 f"table_theta_step {self.table_theta_step} rad): at most 2e7 (~320 MB); use "
                                 "coarser steps")
        _choice(self, "force_model", ("table", "exact"))
        if self.max_substep > 2e-3:
            raise ParameterError(
                f"NumericsParams.max_substep = {self.max_substep} s: the drives need <= 2e-3 s "
                "(default 2e-4 s)")


@dataclass(frozen=True)
class PlantParams:
    """Everything the plant step needs. ``profile("P")`` and ``profile("R")`` build the two profiles."""

    magnet: MagnetParams = field(default_factory=MagnetParams)
    mo: MOParams = field(default_factory=MOParams)
    fluid: FluidParams = field(default_factory=FluidParams)
    contact: ContactParams = field(default_factory=ContactParams)
    drive: DriveParams = field(default_factory=DriveParams)
    sensor: SensorParams = field(default_factory=SensorParams)
    numerics: NumericsParams = field(default_factory=NumericsParams)
    gravity: float = _p(G0, "m/s^2", "std")

    def __post_init__(self) -> None:
        self._check_consistency()  # each part validated itself when it was built

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if dataclasses.is_dataclass(v):
                v.validate()
        self._check_consistency()

    def _check_consistency(self) -> None:
        _positive(self, "gravity")
        if self.sensor.processing_delay >= self.control_period:
            raise ParameterError(f"SensorParams.processing_delay = {self.sensor.processing_delay} s: must be below one "
                                 f"camera frame ({self.control_period:.4g} s); longer delays are latency_frames (whole "
                                 "frames) plus the rest")
        if self.substeps > 20000:
            raise ParameterError(f"{self.substeps} physics substeps per camera frame (camera_rate "
                                 f"{self.sensor.camera_rate} Hz, max_substep {self.numerics.max_substep} s): at most "
                                 "20000; raise max_substep or the camera rate")
        if self.mo.density <= self.fluid.density:
            raise ParameterError(
                f"mo.density = {self.mo.density} kg/m^3 <= fluid.density = {self.fluid.density} kg/m^3: "
                "the MO would float, but the paper says it sediments onto the wall (C2)")

    # -- derived ------------------------------------------------------------------------------
    @property
    def weight(self) -> float:
        """Net gravity minus buoyancy W = m g (1 - rho_f / rho) (N), Eq. 8 with C1's resolution."""
        return self.mo.mass * self.gravity * (1.0 - self.fluid.density / self.mo.density)

    @property
    def force_constant(self) -> float:
        """mu0 chi_e V M^2 (N m): F_m = force_constant * (h . grad) h with h = H / M."""
        return MU0 * self.mo.chi_effective * self.mo.volume * self.magnet.magnetization**2

    @property
    def electrostatic_constant(self) -> float:
        """q_e^2 / (16 pi eps0 eps) (N m^2): image-charge attraction F_el = constant / delta^2 (Eq. 7)."""
        return self.mo.charge**2 / (16.0 * math.pi * 8.8541878128e-12 * self.fluid.permittivity)

    @property
    def viscosity(self) -> float:
        """Dynamic viscosity implied by mu_F = 6 pi mu r (Pa s)."""
        return self.fluid.drag_coefficient / (6.0 * math.pi * self.mo.radius)

    @property
    def control_period(self) -> float:
        return 1.0 / self.sensor.camera_rate

    @property
    def substeps(self) -> int:
        return max(1, math.ceil(self.control_period / self.numerics.max_substep - 1e-9))

    @property
    def substep(self) -> float:
        return self.control_period / self.substeps

    @property
    def magnet_z(self) -> float:
        """Height of the magnet centre: the MO centre in contact minus the depth d."""
        return self.contact.wall_z + self.mo.radius - self.magnet.depth


def replace(obj: Any, **changes: Any) -> Any:
    """``dataclasses.replace`` accepting dotted paths: ``replace(p, **{"mo.radius": 9e-4})``."""
    nested: dict[str, dict[str, Any]] = {}
    flat: dict[str, Any] = {}
    for k, v in changes.items():
        head, _, rest = k.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = v
        else:
            flat[k] = v
    for head, sub in nested.items():
        if not hasattr(obj, head):
            raise KeyError(f"{type(obj).__name__} has no field {head!r}")
        flat[head] = replace(getattr(obj, head), **sub)
    names = _field_names(type(obj))
    for k in flat:
        if k not in names:
            raise KeyError(f"{type(obj).__name__} has no field {k!r}; valid: {sorted(names)}")
    if not _plain(type(obj)):
        return dataclasses.replace(obj, **flat)
    # dataclasses.replace without passing every field through __init__ again (env resets call this once
    # per episode): for a plain dataclass __init__ only stores the fields, then __post_init__ validates.
    new = object.__new__(type(obj))
    new.__dict__.update(obj.__dict__)
    new.__dict__.update(flat)
    post = getattr(new, "__post_init__", None)
    if post is not None:
        post()
    return new


@functools.cache
def _field_names(cls: type) -> frozenset[str]:
    return frozenset(f.name for f in dataclasses.fields(cls))


@functools.cache
def _plain(cls: type) -> bool:
    """Every field set by __init__, no InitVar, no __slots__: replace() may copy the instance dict."""
    fs = dataclasses.fields(cls)
    return all(f.init for f in fs) and len(fs) == len(cls.__dataclass_fields__) and \
        not hasattr(cls, "__slots__")


def profile(name: str = "P") -> PlantParams:
    """The built-in parameter profiles of docs/model.md §0.

    ``"P"``: paper-faithful (printed numbers, uN loads). ``"R"``: physically consistent: density 2506 kg/m^3
    gives m = rho V, Stokes drag in water with beta0 = 3 and the C_d(Re) correction, a 10x stronger magnet
    (forces x100), literal gamma = 5.1e-5 m/N (C5), Kelvin-Voigt constants for N0 = 250 uN.
    """
    name = name.upper()
    if name == "P":
        return PlantParams()
    if name == "R":
        mo = MOParams(mass=2506.0 * 4.0 / 3.0 * math.pi * 1e-9)
        return PlantParams(
            magnet=MagnetParams(magnetization=6.0e5),
            mo=mo,
            fluid=FluidParams(drag_coefficient=6 * math.pi * 1e-3 * 1e-3, wall_factor=3.0,
                              drag_law="schiller_naumann"),
            contact=ContactParams(rolling_gamma=5.1e-5, stiffness=140.0, damping=7.7e-2),
        )
    raise ParameterError(f"unknown profile {name!r}: use 'P' (paper-faithful) or 'R' (physical)")


def force_scale(params: PlantParams) -> float:
    """Dimensionless force scale for limits, reward scales and gains (C19): 1 in Profile P, the ratio of
    ``force_constant`` mu0 chi_e V M^2 to Profile P's otherwise (about 100 in Profile R)."""
    return params.force_constant / PlantParams().force_constant
