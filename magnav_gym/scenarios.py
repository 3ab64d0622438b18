"""Reference trajectories, the paper's presets, reference families, and domain-randomisation specs
(docs/model.md §1.14, §5.6, C4, C21; the row layout and the closed forms are in ``physics/reference.py``).

Presets (``SCENARIOS``):

* ``mc``    -- Table 1 Monte Carlo setting: x* = 0.018 sin(2 pi 0.25 t) m, T = 12 s. MagNav-v0's default.
* ``sim``   -- Sec. 3 / Table 4 simulation setting: A = -0.03 m, omega = 1.26 rad/s. T = 12 s here; Table 4's In
  values imply runs of >= 110 s that no single horizon reconciles (C3), so compare N_rms, not In.
* ``bench`` -- Sec. 3 bench setting: A = -0.018 m, omega = 0.62 rad/s, T = 20.3 s (two periods).
* ``random`` -- a multi-sine with random amplitudes, frequencies and phases, redrawn every episode.
* one preset per reference family (``FAMILIES``), redrawn every episode: ``sine``, ``multisine``,
  ``point_to_point``, ``chirp``, ``transit``, ``triangle``; and ``train_mix``, a family drawn per episode
  from ``TRAIN_FAMILIES``.

Reference families (``kind: family``; each drawn per episode from the plant stream, so every controller
gets the same reference for the same trial seed; every drawn reference starts at x*(0) = 0, where the MO
rests, and stays within ``bound`` of it):

| family | what | parameters (defaults) |
|---|---|---|
| sine | A sin(w t) | abs A 5-30 mm (random sign), w 0.5-2.0 rad/s log-uniform: holds the paper's three settings |
| multisine | 2-4 sines, random phases | total amplitude 5-25 mm, w 0.3-2.0 rad/s log-uniform |
| point_to_point | minimum-jerk moves with dwells | steps 3-25 mm, moves 0.6-3 s, dwells 0.3-3 s, first dwell 0-2 s |
| chirp | A sin(w0 t + beta t^2/2) | A 10-25 mm, sweep 0.3-0.8 <-> 1.5-2.5 rad/s over the horizon, up or down |
| transit | out and back at constant speed | 15-35 mm at 5-25 mm/s, speed ramps 0.3-1 s, dwell 0.5-2 s |
| triangle | rounded triangle wave | A 8-25 mm, w 0.5-1.6 rad/s, rounding 0.02-0.1 |

``TRAIN_FAMILIES`` (sine, multisine, point_to_point) are what the shipped learned controllers train on;
``TEST_FAMILIES`` (chirp, transit, triangle) are never drawn in training and are held out for evaluation.

Randomisation draws each listed parameter per episode, with an explicit mode:
``scale`` v (1 + sigma xi), ``offset`` v + sigma xi, ``absolute`` loc + sigma xi (see ``Perturbation``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from dataclasses import dataclass, field

import numpy as np

from .params import MAX_LATENCY_FRAMES, ParameterError, PlantParams, replace
from .physics.reference import (N_REF_COMPONENTS, N_SHAPES, REFERENCE_FIELDS, SHAPE0, SHAPE_KINDS, SHAPE_WIDTH,
                                SINE0, reference_at, reference_values)

__all__ = ["ScenarioParams", "FamilyParams", "SCENARIOS", "FAMILIES", "TRAIN_FAMILIES", "TEST_FAMILIES",
           "scenario", "reference_at", "reference_values", "Perturbation", "RandomizationParams",
           "apply_perturbation", "TABLE1", "TABLE1_PLUS_KR0"]


def _f(default, unit, doc=""):
    return field(default=default, metadata={"unit": unit, "doc": doc})


def _range(obj, name: str, lo_min: float = 0.0) -> None:
    lo, hi = getattr(obj, name)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo_min <= lo <= hi):
        unit = obj.__dataclass_fields__[name].metadata.get("unit", "")
        raise ParameterError(f"{type(obj).__name__}.{name} = {(lo, hi)} {unit}: need finite "
                             f"{lo_min} <= low <= high")


def _loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi)))) if lo > 0 else float(rng.uniform(lo, hi))


def _sign(rng: np.random.Generator) -> float:
    return 1.0 if rng.random() < 0.5 else -1.0


@dataclass(frozen=True)
class SineFamily:
    amplitude: tuple[float, float] = _f((0.005, 0.03), "m", "|A| range (sign drawn +-)")
    omega: tuple[float, float] = _f((0.5, 2.0), "rad/s", "log-uniform")

    def validate(self) -> None:
        _range(self, "amplitude")
        _range(self, "omega", 1e-6)

    def draw(self, rng, horizon):
        a = _sign(rng) * rng.uniform(*self.amplitude)
        return [(a, _loguniform(rng, *self.omega), 0.0)], []


@dataclass(frozen=True)
class MultisineFamily:
    components: tuple[int, int] = _f((2, 4), "-", f"number of sines (at most {N_REF_COMPONENTS})")
    amplitude: tuple[float, float] = _f((0.005, 0.025), "m", "sum of |A_k|")
    omega: tuple[float, float] = _f((0.3, 2.0), "rad/s", "log-uniform per sine")

    def validate(self) -> None:
        lo, hi = self.components
        if not 1 <= lo <= hi <= N_REF_COMPONENTS:
            raise ParameterError(f"MultisineFamily.components = {self.components}: need 1 <= low <= high <= "
                                 f"{N_REF_COMPONENTS}")
        _range(self, "amplitude")
        _range(self, "omega", 1e-6)

    def draw(self, rng, horizon):
        k = int(rng.integers(self.components[0], self.components[1] + 1))
        total = rng.uniform(*self.amplitude)
        w = rng.dirichlet(np.ones(k))
        return [(total * w[j] * _sign(rng), _loguniform(rng, *self.omega), rng.uniform(0, 2 * math.pi))
                for j in range(k)], []


@dataclass(frozen=True)
class PointToPointFamily:
    step: tuple[float, float] = _f((0.003, 0.025), "m", "|move| range (sign drawn, kept within the bound)")
    duration: tuple[float, float] = _f((0.6, 3.0), "s", "duration of one minimum-jerk move")
    dwell: tuple[float, float] = _f((0.3, 3.0), "s", "rest between moves")
    first_dwell: tuple[float, float] = _f((0.0, 2.0), "s", "rest before the first move")

    def validate(self) -> None:
        _range(self, "step")
        _range(self, "duration", 1e-3)
        _range(self, "dwell")
        _range(self, "first_dwell")

    def draw(self, rng, horizon, bound):
        shapes, t, pos = [], rng.uniform(*self.first_dwell), 0.0
        while t < horizon and len(shapes) < N_SHAPES:
            d = _sign(rng) * rng.uniform(*self.step)
            if abs(pos + d) > bound:
                d = -d
            if abs(pos + d) > bound:  # a step longer than the bound: go to the far side's edge
                d = math.copysign(bound, -pos) - pos
            dur = rng.uniform(*self.duration)
            shapes.append(("step", t, dur, d, 0.0))
            pos += d
            t += dur + rng.uniform(*self.dwell)
        return [], shapes


@dataclass(frozen=True)
class ChirpFamily:
    amplitude: tuple[float, float] = _f((0.01, 0.025), "m", "|A| range (sign drawn)")
    omega_low: tuple[float, float] = _f((0.3, 0.8), "rad/s", "the sweep's low frequency")
    omega_high: tuple[float, float] = _f((1.5, 2.5), "rad/s", "the sweep's high frequency")

    def validate(self) -> None:
        _range(self, "amplitude")
        _range(self, "omega_low")
        _range(self, "omega_high")

    def draw(self, rng, horizon):
        a = _sign(rng) * rng.uniform(*self.amplitude)
        w0, w1 = rng.uniform(*self.omega_low), rng.uniform(*self.omega_high)
        if rng.random() < 0.5:  # down-sweep
            w0, w1 = w1, w0
        return [], [("chirp", a, w0, (w1 - w0) / horizon, 0.0)]


@dataclass(frozen=True)
class TransitFamily:
    distance: tuple[float, float] = _f((0.015, 0.035), "m", "one-way distance (direction drawn)")
    speed: tuple[float, float] = _f((0.005, 0.025), "m/s", "cruise speed (raised if the trip would not fit)")
    ramp: tuple[float, float] = _f((0.3, 1.0), "s", "duration of the speed-up and slow-down")
    dwell: tuple[float, float] = _f((0.5, 2.0), "s", "rest before the trip and at the far end")

    def validate(self) -> None:
        _range(self, "distance")
        _range(self, "speed", 1e-6)
        _range(self, "ramp", 1e-3)
        _range(self, "dwell")

    def draw(self, rng, horizon, bound):
        d = min(rng.uniform(*self.distance), bound)
        v, tau = rng.uniform(*self.speed), rng.uniform(*self.ramp)
        t0, dwell = rng.uniform(*self.dwell), rng.uniform(*self.dwell)
        room = horizon - t0 - dwell - 2 * tau - 0.5  # leave 0.5 s at rest at the end
        if room <= 0:
            raise ParameterError(f"transit: horizon {horizon} s is too short for the dwells and ramps")
        v = max(v, 2 * d / room)
        leg = d / v + tau  # t1 - t0 of one RAMP: covers v (t1 - t0 - tau) = d
        s = _sign(rng)
        t1 = t0 + leg
        t2 = t1 + dwell
        return [], [("ramp", t0, t1, s * v, tau), ("ramp", t2, t2 + leg, -s * v, tau)]


@dataclass(frozen=True)
class TriangleFamily:
    amplitude: tuple[float, float] = _f((0.008, 0.025), "m", "|A| range (sign drawn)")
    omega: tuple[float, float] = _f((0.5, 1.6), "rad/s", "log-uniform")
    rounding: tuple[float, float] = _f((0.02, 0.1), "-", "eps of the rounded reversals (0 = sharp)")

    def validate(self) -> None:
        _range(self, "amplitude")
        _range(self, "omega", 1e-6)
        lo, hi = self.rounding
        if not 0 < lo <= hi < 1:
            raise ParameterError(f"TriangleFamily.rounding = {self.rounding}: need 0 < low <= high < 1")

    def draw(self, rng, horizon):
        a = _sign(rng) * rng.uniform(*self.amplitude)
        return [], [("triangle", a, _loguniform(rng, *self.omega), 0.0, rng.uniform(*self.rounding))]


@dataclass(frozen=True)
class FamilyParams:
    """Parameter ranges of every reference family (see the table in the module docstring)."""

    sine: SineFamily = field(default_factory=SineFamily)
    multisine: MultisineFamily = field(default_factory=MultisineFamily)
    point_to_point: PointToPointFamily = field(default_factory=PointToPointFamily)
    chirp: ChirpFamily = field(default_factory=ChirpFamily)
    transit: TransitFamily = field(default_factory=TransitFamily)
    triangle: TriangleFamily = field(default_factory=TriangleFamily)

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            getattr(self, f.name).validate()


FAMILIES = tuple(f.name for f in dataclasses.fields(FamilyParams))
TRAIN_FAMILIES = ("sine", "multisine", "point_to_point")
TEST_FAMILIES = ("chirp", "transit", "triangle")
_BOUNDED = ("point_to_point", "transit")  # families that take the bound into their draw


def build_row(offset: float, sines, shapes) -> np.ndarray:
    """A reference row from an offset, (A, w, p) sines and (kind, p0, p1, p2, p3) shapes."""
    if len(sines) > N_REF_COMPONENTS:
        raise ParameterError(f"at most {N_REF_COMPONENTS} sines per reference, got {len(sines)}")
    if len(shapes) > N_SHAPES:
        raise ParameterError(f"at most {N_SHAPES} shapes per reference, got {len(shapes)}")
    row = np.zeros(len(REFERENCE_FIELDS))
    row[0] = offset
    for j, (a, w, p) in enumerate(sines):
        row[SINE0 + 3 * j: SINE0 + 3 * j + 3] = (a, w, p)
    for j, (kind, *prm) in enumerate(shapes):
        c = SHAPE0 + SHAPE_WIDTH * j
        row[c] = SHAPE_KINDS[kind]
        row[c + 1: c + SHAPE_WIDTH] = prm
    return row


def _bounded(row: np.ndarray, horizon: float, bound: float) -> np.ndarray:
    """Shift the row to start at x*(0) = 0 and scale it down if it leaves [-bound, bound] within the horizon
    (checked on a 10 ms grid: between grid points it may exceed the bound by ~1e-5 of it)."""
    row = row.copy()
    row[0] -= reference_at(row, 0.0)[0]
    x, _ = reference_values(row, np.linspace(0.0, horizon, int(horizon * 100) + 2))
    peak = float(np.max(np.abs(x)))
    if peak > bound:
        scale = bound / peak
        row[0] *= scale
        row[SINE0:SHAPE0:3] *= scale  # sine amplitudes
        for j in range(N_SHAPES):  # shape amplitudes (STEP: distance, RAMP: speed, CHIRP/TRIANGLE: A)
            c = SHAPE0 + SHAPE_WIDTH * j
            kind = int(row[c])
            if kind:
                row[c + (3 if kind in (1, 2) else 1)] *= scale
    return row


@dataclass(frozen=True)
class ScenarioParams:
    """The reference x*(t) and the horizon."""

    kind: str = _f("sine", "-", "'sine' | 'multisine' (components) | 'shapes' | 'random' | 'family'")
    amplitude: float = _f(0.018, "m", "sine amplitude A_m (paper T1)")
    omega: float = _f(2 * math.pi * 0.25, "rad/s", "sine angular frequency (paper T1: f = 0.25 Hz)")
    phase: float = _f(0.0, "rad")
    offset: float = _f(0.0, "m")
    components: tuple[tuple[float, float, float], ...] = _f(
        (), "(m, rad/s, rad)", f"multisine (amplitude, omega, phase) triples, at most {N_REF_COMPONENTS}")
    shapes: tuple[tuple[str, float, float, float, float], ...] = _f(
        (), "see physics/reference.py", f"kind 'shapes': fixed (kind, p0, p1, p2, p3) shapes, at most "
        f"{N_SHAPES}, kinds {sorted(SHAPE_KINDS)}; added to the sines of 'components'")
    random_amplitude: tuple[float, float] = _f((0.004, 0.025), "m", "total amplitude range of 'random'")
    random_omega: tuple[float, float] = _f((0.3, 2.0), "rad/s", "frequency range of 'random'")
    random_components: int = _f(2, "-", "number of sines of 'random'")
    families: tuple[str, ...] = _f(TRAIN_FAMILIES, "-", f"kind 'family': drawn uniformly per episode from "
                                   f"{FAMILIES}")
    family: FamilyParams = field(default_factory=FamilyParams, metadata={
        "unit": "-", "doc": "parameter ranges of the families"})
    bound: float = _f(0.035, "m", "kind 'family': |x*(t)| stays below it (the stage travels +-60 mm)")
    horizon: float = _f(12.0, "s", "episode length T (paper T1)")

    def validate(self) -> None:
        kinds = ("sine", "multisine", "shapes", "random", "family")
        if self.kind not in kinds:
            raise ParameterError(f"scenario.kind = {self.kind!r}: must be one of {kinds}")
        if not (math.isfinite(self.horizon) and 0 < self.horizon <= 3600):
            raise ParameterError(f"scenario.horizon = {self.horizon} s: must be in (0, 3600]")
        for name in ("amplitude", "omega", "phase", "offset"):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(f"scenario.{name} = {getattr(self, name)}: must be finite")
        if len(self.components) > N_REF_COMPONENTS:
            raise ParameterError(f"scenario.components: at most {N_REF_COMPONENTS} sines")
        if self.kind == "multisine" and not self.components:
            raise ParameterError("scenario.kind = 'multisine' needs scenario.components")
        if len(self.shapes) > N_SHAPES:
            raise ParameterError(f"scenario.shapes: at most {N_SHAPES} shapes")
        for s in self.shapes:
            if s[0] not in SHAPE_KINDS:
                raise ParameterError(f"scenario.shapes: unknown kind {s[0]!r}; kinds: {sorted(SHAPE_KINDS)}")
        if self.kind == "shapes" and not self.shapes:
            raise ParameterError("scenario.kind = 'shapes' needs scenario.shapes")
        if not all(math.isfinite(v) for c in self.components for v in c) or \
                not all(math.isfinite(v) for s in self.shapes for v in s[1:]):
            raise ParameterError("scenario.components / shapes contain non-finite values")
        if not 1 <= self.random_components <= N_REF_COMPONENTS:
            raise ParameterError(f"scenario.random_components must be in 1..{N_REF_COMPONENTS}")
        for name in ("random_amplitude", "random_omega"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
                raise ParameterError(f"scenario.{name} = {(lo, hi)}: need 0 <= low <= high")
        if max(abs(self.amplitude), *(abs(c[0]) for c in self.components), 0.0) > 0.1:
            raise ParameterError("scenario amplitude > 0.1 m: did you pass millimetres?")
        if not (math.isfinite(self.bound) and 0 < self.bound <= 0.06):
            raise ParameterError(f"scenario.bound = {self.bound} m: must be in (0, 0.06] (the stage travel)")
        if self.kind == "family":
            if not self.families:
                raise ParameterError("scenario.kind = 'family' needs scenario.families")
            for name in self.families:
                if name not in FAMILIES:
                    raise ParameterError(f"scenario.families: unknown family {name!r}; families: {FAMILIES}")
        self.family.validate()

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """The reference row (len(REFERENCE_FIELDS),) of one episode (random kinds draw from ``rng``)."""
        if self.kind == "sine":
            return build_row(self.offset, [(self.amplitude, self.omega, self.phase)], [])
        if self.kind in ("multisine", "shapes"):
            return build_row(self.offset, list(self.components), list(self.shapes))
        if self.kind == "random":
            k = self.random_components
            total = rng.uniform(*self.random_amplitude)
            w = rng.dirichlet(np.ones(k))
            comps = [(total * w[j] * rng.choice((-1.0, 1.0)), rng.uniform(*self.random_omega),
                      rng.uniform(0, 2 * math.pi)) for j in range(k)]
            # start at x* = 0 like the paper's runs: shift the offset
            return build_row(self.offset - sum(a * math.sin(p) for a, _, p in comps), comps, [])
        name = self.families[int(rng.integers(len(self.families)))] if len(self.families) > 1 \
            else self.families[0]
        fam = getattr(self.family, name)
        sines, shapes = fam.draw(rng, self.horizon, self.bound) if name in _BOUNDED else \
            fam.draw(rng, self.horizon)
        row = _bounded(build_row(0.0, sines, shapes), self.horizon, self.bound)
        row[0] += self.offset
        return row

    def family_of(self, row) -> str:
        """The family name of a drawn row (by its shapes), for reports; '' for fixed kinds."""
        if self.kind != "family":
            return ""
        kinds = {int(k) for k in np.asarray(row)[SHAPE0::SHAPE_WIDTH] if k}
        inv = {v: k for k, v in SHAPE_KINDS.items()}
        named = {"step": "point_to_point", "ramp": "transit", "chirp": "chirp", "triangle": "triangle"}
        if kinds:
            return named[inv[min(kinds)]]
        n_sines = int(np.count_nonzero(np.asarray(row)[SINE0:SHAPE0:3]))
        return "sine" if n_sines == 1 and "sine" in self.families else "multisine"


def _family(*names: str, horizon: float = 12.0) -> ScenarioParams:
    return ScenarioParams(kind="family", families=names, horizon=horizon)


SCENARIOS: dict[str, ScenarioParams] = {
    "mc": ScenarioParams(),
    "sim": ScenarioParams(amplitude=-0.03, omega=1.26),
    "bench": ScenarioParams(amplitude=-0.018, omega=0.62, horizon=round(2 * 2 * math.pi / 0.62, 1)),
    "random": ScenarioParams(kind="random"),
    **{name: _family(name) for name in FAMILIES},
    "train_mix": _family(*TRAIN_FAMILIES),
}


def scenario(name: str) -> ScenarioParams:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ParameterError(f"unknown scenario {name!r}; presets: {sorted(SCENARIOS)}") from None


# ---------------------------------------------------------------------------------- randomisation
VIRTUAL_PARAMS = {
    "drive.coupling": "scales couple_c with the lag drive and both torque constants with the DC drive "
                      "(C18: the paper's 'electromechanical coupling' is undefined)",
}


@dataclass(frozen=True)
class Perturbation:
    """One randomised parameter.

    param: a dotted ``PlantParams`` float field (e.g. ``fluid.drag_coefficient``) or ``drive.coupling``.
    mode: ``scale`` v0 (1 + sigma xi); ``offset`` v0 + sigma xi; ``absolute`` loc + sigma xi (loc given).
    distribution: ``normal`` (xi ~ N(0, 1)) or ``uniform`` (xi ~ U(-1, 1)).
    The result is clipped to [``minimum``, ``maximum``] (parameters must stay physical).
    """

    param: str = _f("fluid.drag_coefficient", "-")
    mode: str = _f("scale", "-", "'scale' | 'offset' | 'absolute'")
    distribution: str = _f("normal", "-", "'normal' | 'uniform'")
    sigma: float = _f(0.1, "same as the mode", "paper T1 gives no value; 0.1 reconstructed (C21)")
    loc: float = _f(0.0, "parameter unit", "centre for mode 'absolute'")
    minimum: float = _f(1e-12, "parameter unit", "lower clip")
    maximum: float = _f(math.inf, "parameter unit", "upper clip (e.g. k_frD <= k_frS)")

    def validate(self, base: PlantParams) -> None:
        if self.mode not in ("scale", "offset", "absolute"):
            raise ParameterError(f"perturbation {self.param}: mode {self.mode!r} must be scale|offset|absolute")
        if self.distribution not in ("normal", "uniform"):
            raise ParameterError(f"perturbation {self.param}: distribution {self.distribution!r} "
                                 "must be normal|uniform")
        if not (math.isfinite(self.sigma) and self.sigma >= 0):
            raise ParameterError(f"perturbation {self.param}: sigma = {self.sigma} must be >= 0")
        if not (math.isfinite(self.loc) and not math.isnan(self.minimum) and not math.isnan(self.maximum)
                and self.minimum <= self.maximum):
            raise ParameterError(f"perturbation {self.param}: loc = {self.loc}, minimum = {self.minimum}, maximum = "
                                 f"{self.maximum}: need a finite loc and minimum <= maximum")
        if self.param not in VIRTUAL_PARAMS:
            base_value(base, self.param)
        # every value the draw can give must make a valid plant: check the extremes now, not after thousands of
        # steps (a normal draw is checked at +-6 sigma: beyond, one episode in 5e8)
        k = 6.0 if self.distribution == "normal" else 1.0
        v0 = 1.0 if self.param in VIRTUAL_PARAMS else base_value(base, self.param)
        centre, half = {"scale": (v0, v0 * self.sigma), "offset": (v0, self.sigma),
                        "absolute": (self.loc, self.sigma)}[self.mode]
        integer = self.param not in VIRTUAL_PARAMS and is_integer_param(base, self.param)
        if integer and not (math.isfinite(self.maximum) and math.isfinite(self.minimum)):
            raise ParameterError(f"perturbation {self.param} draws an integer: give it a finite minimum and maximum "
                                 f"(e.g. minimum: 0, maximum <= {MAX_LATENCY_FRAMES} for sensor.latency_frames)")
        for v in (centre - k * abs(half), centre + k * abs(half)):
            v = min(max(v, self.minimum), self.maximum)
            if integer:
                v = self._round(v)
            try:
                apply_perturbation(base, {self.param: v})
            except ParameterError as exc:
                raise ParameterError(f"perturbation {self.param} can draw {v:g}, which is not a valid plant "
                                     f"({exc}); narrow it with minimum / maximum") from None

    def draw(self, base: PlantParams, rng: np.random.Generator) -> float:
        xi = rng.standard_normal() if self.distribution == "normal" else rng.uniform(-1.0, 1.0)
        v0 = 1.0 if self.param in VIRTUAL_PARAMS else base_value(base, self.param)
        if self.mode == "scale":
            v = v0 * (1.0 + self.sigma * xi)
        elif self.mode == "offset":
            v = v0 + self.sigma * xi
        else:
            v = self.loc + self.sigma * xi
        v = min(max(v, self.minimum), self.maximum)
        if self.param not in VIRTUAL_PARAMS and is_integer_param(base, self.param):
            return self._round(v)
        return v

    def _round(self, v: float) -> int:
        # nearest integer inside [minimum, maximum]; the default minimum (1e-12, a positivity guard for real
        # parameters) must not forbid 0, hence the tolerance
        lo, hi = math.ceil(self.minimum - 1e-9), math.floor(self.maximum + 1e-9)
        return int(min(max(math.floor(v + 0.5), lo), hi))


def _leaf(base: PlantParams, dotted: str):
    obj = base
    for part in dotted.split("."):
        if not hasattr(obj, part):
            raise ParameterError(f"randomised parameter {dotted!r} does not exist in PlantParams; e.g. "
                                 f"'fluid.drag_coefficient', 'contact.dynamic_friction', 'contact.rolling_k0', "
                                 f"or one of {sorted(VIRTUAL_PARAMS)}")
        obj = getattr(obj, part)
    if isinstance(obj, bool) or not isinstance(obj, (int, float)):
        raise ParameterError(f"randomised parameter {dotted!r} is not a number")
    return obj


def base_value(base: PlantParams, dotted: str) -> float:
    return float(_leaf(base, dotted))


def is_integer_param(base: PlantParams, dotted: str) -> bool:
    """Integer parameters (e.g. ``sensor.latency_frames``) are drawn, then rounded to the nearest integer."""
    return _integer_field(type(base), dotted)


@functools.cache
def _integer_field(cls: type, dotted: str) -> bool:
    head, _, rest = dotted.partition(".")
    hints = typing.get_type_hints(cls)
    tp = hints[head]
    return _integer_field(tp, rest) if rest else tp is int


TABLE1 = (
    Perturbation("fluid.drag_coefficient"),
    Perturbation("contact.dynamic_friction"),
    Perturbation("drive.coupling"),
)
# C21b: with Profile P the MO rolls and never slides, so k_frD alone exercises no contact uncertainty
TABLE1_PLUS_KR0 = TABLE1 + (Perturbation("contact.rolling_k0"),)


@dataclass(frozen=True)
class RandomizationParams:
    """Per-episode domain randomisation (docs/model.md §5.6)."""

    enabled: bool = _f(True, "-")
    perturbations: tuple[Perturbation, ...] = _f(
        TABLE1_PLUS_KR0, "-", "Table 1's mu_F, k_frD and drive coupling, plus k_r0 (C21b)")

    def validate(self, base: PlantParams) -> None:
        seen = set()
        for p in self.perturbations:
            p.validate(base)
            if p.param in seen:
                raise ParameterError(f"randomisation lists {p.param!r} twice")
            if p.param == "sensor.latency_frames" and not p.maximum <= MAX_LATENCY_FRAMES:
                raise ParameterError(f"perturbation sensor.latency_frames needs maximum <= "
                                     f"{MAX_LATENCY_FRAMES} frames (it sizes the camera buffer), got {p.maximum}")
            seen.add(p.param)

    def upper_bound(self, base: PlantParams, dotted: str) -> float:
        """The largest value ``dotted`` can take in an episode (its base value if it is not randomised)."""
        v = base_value(base, dotted)
        if self.enabled:
            for p in self.perturbations:
                if p.param == dotted:
                    return max(v, p.maximum)
        return v

    def sample(self, base: PlantParams, rng: np.random.Generator) -> dict[str, float]:
        if not self.enabled:
            return {}
        return {p.param: p.draw(base, rng) for p in self.perturbations}


def apply_perturbation(base: PlantParams, values: dict[str, float]) -> PlantParams:
    """``base`` with the sampled values; ``drive.coupling`` is a factor (see ``VIRTUAL_PARAMS``)."""
    changes = dict(values)
    factor = changes.pop("drive.coupling", None)
    if factor is not None:
        d = base.drive
        if d.model == "lag":
            changes["drive.couple_c"] = min(d.couple_c * factor, 0.999)
        else:
            changes["drive.torque_constant_x"] = d.torque_constant_x * factor
            changes["drive.torque_constant_theta"] = d.torque_constant_theta * factor
    try:
        return replace(base, **changes) if changes else base
    except (KeyError, TypeError) as exc:
        raise ParameterError(f"cannot apply perturbation {values}: {exc}") from None
