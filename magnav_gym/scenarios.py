"""Reference trajectories, the paper's presets, and domain-randomisation specs (MODEL.md §1.14, §5.6, C4, C21).

Presets (``SCENARIOS``):

* ``mc``    -- Table 1 Monte Carlo setting: x* = 0.018 sin(2 pi 0.25 t) m, T = 12 s. MagNav-v0's default.
* ``sim``   -- Sec. 3 / Table 4 simulation setting: A = -0.03 m, omega = 1.26 rad/s. T = 12 s here; Table 4's In
  values imply runs of >= 110 s that no single horizon reconciles (C3), so compare N_rms, not In.
* ``bench`` -- Sec. 3 bench setting: A = -0.018 m, omega = 0.62 rad/s, T = 20.3 s (two periods).
* ``random`` -- a multi-sine with random amplitudes, frequencies and phases, redrawn every episode, for
  training controllers that generalise beyond one sine.

Randomisation draws each listed parameter per episode, with an explicit mode:
``scale`` v (1 + sigma xi), ``offset`` v + sigma xi, ``absolute`` loc + sigma xi (see ``Perturbation``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .params import ParameterError, PlantParams, replace
from .physics.plant import N_REF_COMPONENTS, REFERENCE_FIELDS


def _f(default, unit, doc=""):
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class ScenarioParams:
    """The reference x*(t) and the horizon."""

    kind: str = _f("sine", "-", "'sine' | 'multisine' (components) | 'random' (redrawn every episode)")
    amplitude: float = _f(0.018, "m", "sine amplitude A_m (paper T1)")
    omega: float = _f(2 * math.pi * 0.25, "rad/s", "sine angular frequency (paper T1: f = 0.25 Hz)")
    phase: float = _f(0.0, "rad")
    offset: float = _f(0.0, "m")
    components: tuple[tuple[float, float, float], ...] = _f(
        (), "(m, rad/s, rad)", f"multisine (amplitude, omega, phase) triples, at most {N_REF_COMPONENTS}")
    random_amplitude: tuple[float, float] = _f((0.004, 0.025), "m", "total amplitude range of 'random'")
    random_omega: tuple[float, float] = _f((0.3, 2.0), "rad/s", "frequency range of 'random'")
    random_components: int = _f(2, "-", "number of sines of 'random'")
    horizon: float = _f(12.0, "s", "episode length T (paper T1)")

    def validate(self) -> None:
        if self.kind not in ("sine", "multisine", "random"):
            raise ParameterError(f"scenario.kind = {self.kind!r}: must be 'sine', 'multisine' or 'random'")
        if not (math.isfinite(self.horizon) and self.horizon > 0):
            raise ParameterError(f"scenario.horizon = {self.horizon} s: must be > 0")
        if len(self.components) > N_REF_COMPONENTS:
            raise ParameterError(f"scenario.components: at most {N_REF_COMPONENTS} sines")
        if self.kind == "multisine" and not self.components:
            raise ParameterError("scenario.kind = 'multisine' needs scenario.components")
        if not 1 <= self.random_components <= N_REF_COMPONENTS:
            raise ParameterError(f"scenario.random_components must be in 1..{N_REF_COMPONENTS}")
        for name in ("random_amplitude", "random_omega"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ParameterError(f"scenario.{name} = {(lo, hi)}: need 0 <= low <= high")
        if max(abs(self.amplitude), *(abs(c[0]) for c in self.components), 0.0) > 0.1:
            raise ParameterError("scenario amplitude > 0.1 m: did you pass millimetres?")

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """The reference row (len(REFERENCE_FIELDS),) of one episode (random kinds draw from ``rng``)."""
        row = np.zeros(len(REFERENCE_FIELDS))
        row[0] = self.offset
        if self.kind == "sine":
            comps = [(self.amplitude, self.omega, self.phase)]
        elif self.kind == "multisine":
            comps = list(self.components)
        else:
            k = self.random_components
            total = rng.uniform(*self.random_amplitude)
            w = rng.dirichlet(np.ones(k))
            comps = [(total * w[j] * rng.choice((-1.0, 1.0)), rng.uniform(*self.random_omega),
                      rng.uniform(0, 2 * math.pi)) for j in range(k)]
            # start at x* = 0 like the paper's runs: shift the offset
            row[0] = self.offset - sum(a * math.sin(p) for a, _, p in comps)
        for j, (a, w_, p) in enumerate(comps):
            row[1 + 3 * j: 4 + 3 * j] = (a, w_, p)
        return row


SCENARIOS: dict[str, ScenarioParams] = {
    "mc": ScenarioParams(),
    "sim": ScenarioParams(amplitude=-0.03, omega=1.26),
    "bench": ScenarioParams(amplitude=-0.018, omega=0.62, horizon=round(2 * 2 * math.pi / 0.62, 1)),
    "random": ScenarioParams(kind="random"),
}


def scenario(name: str) -> ScenarioParams:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ParameterError(f"unknown scenario {name!r}; presets: {sorted(SCENARIOS)}") from None


@nb.njit(cache=True)
def reference_at(row, t):
    """x*(t), x*'(t) of one reference row."""
    x = row[0]
    v = 0.0
    for j in range(N_REF_COMPONENTS):
        a = row[1 + 3 * j]
        if a != 0.0:
            w = row[2 + 3 * j]
            ph = w * t + row[3 + 3 * j]
            x += a * math.sin(ph)
            v += a * w * math.cos(ph)
    return x, v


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
        if self.param not in VIRTUAL_PARAMS:
            base_value(base, self.param)

    def draw(self, base: PlantParams, rng: np.random.Generator) -> float:
        xi = rng.standard_normal() if self.distribution == "normal" else rng.uniform(-1.0, 1.0)
        v0 = 1.0 if self.param in VIRTUAL_PARAMS else base_value(base, self.param)
        if self.mode == "scale":
            v = v0 * (1.0 + self.sigma * xi)
        elif self.mode == "offset":
            v = v0 + self.sigma * xi
        else:
            v = self.loc + self.sigma * xi
        return min(max(v, self.minimum), self.maximum)


def base_value(base: PlantParams, dotted: str) -> float:
    obj = base
    for part in dotted.split("."):
        if not hasattr(obj, part):
            raise ParameterError(f"randomised parameter {dotted!r} does not exist in PlantParams; e.g. "
                                 f"'fluid.drag_coefficient', 'contact.dynamic_friction', 'contact.rolling_k0', "
                                 f"or one of {sorted(VIRTUAL_PARAMS)}")
        obj = getattr(obj, part)
    if isinstance(obj, bool) or not isinstance(obj, (int, float)):
        raise ParameterError(f"randomised parameter {dotted!r} is not a number")
    return float(obj)


TABLE1 = (
    Perturbation("fluid.drag_coefficient"),
    Perturbation("contact.dynamic_friction"),
    Perturbation("drive.coupling"),
)
# C21b: with Profile P the MO rolls and never slides, so k_frD alone exercises no contact uncertainty
TABLE1_PLUS_KR0 = TABLE1 + (Perturbation("contact.rolling_k0"),)


@dataclass(frozen=True)
class RandomizationParams:
    """Per-episode domain randomisation (MODEL.md §5.6)."""

    enabled: bool = _f(True, "-")
    perturbations: tuple[Perturbation, ...] = _f(
        TABLE1_PLUS_KR0, "-", "Table 1's mu_F, k_frD and drive coupling, plus k_r0 (C21b)")

    def validate(self, base: PlantParams) -> None:
        seen = set()
        for p in self.perturbations:
            p.validate(base)
            if p.param in seen:
                raise ParameterError(f"randomisation lists {p.param!r} twice")
            seen.add(p.param)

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
