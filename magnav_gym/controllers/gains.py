"""Gains of the scripted controllers: YAML files in ``configs/controllers/`` read by the strict config loader
(``config.from_dict``) into frozen dataclasses, and the registry of scripted controller names.

Every scripted name (``magnav evaluate --policy NAME``, ``compare --policies``, benchmark's scripted list,
``units.make_unit_policy``) resolves through ``PRESETS``: a name -> its gains file. A file names the
implementation it configures with ``controller: mode1 | mode2 | mode3`` and lists every gain of that
implementation (a missing or unknown key is an error naming it). Two sets ship (docs/model.md §5.8):

* ``mode1``, ``mode2``, ``mode3`` -- the project's improved baselines (R_x with the friction/drag
  feed-forward of E6);
* ``mode1-paper``, ``mode2-paper``, ``mode3-paper`` -- the controllers as the paper's text describes them
  (R_x on the measured error only), with the gains of issue 22.

Force-loop gains are Profile P values; the controllers multiply them by the profile's force scale.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ConfigError, config_root, from_dict, load_yaml, resolve_config_path, to_dict
from ..params import ParameterError, UserInputError

PRESETS = {
    "mode1": "mode1.yaml",
    "mode2": "mode2.yaml",
    "mode3": "mode3.yaml",
    "mode1-paper": "mode1_paper.yaml",
    "mode2-paper": "mode2_paper.yaml",
    "mode3-paper": "mode3_paper.yaml",
}


def _g(unit: str, doc: str, default=dataclasses.MISSING):
    return field(default=default, metadata={"unit": unit, "doc": doc})


def _check(obj, rule: str, *names: str) -> None:
    """Each named gain finite and, by ``rule``, any sign / >= 0 / > 0 (arrays: every entry)."""
    for n in names:
        v = np.asarray(getattr(obj, n), dtype=float)
        if not np.all(np.isfinite(v)):
            raise ParameterError(f"{n} = {getattr(obj, n)!r}: must be finite")
        if (rule == ">=0" and np.any(v < 0)) or (rule == ">0" and np.any(v <= 0)):
            raise ParameterError(f"{n} = {getattr(obj, n)!r}: must be {rule.replace('0', ' 0')} ({_doc(obj, n)})")


def _doc(obj, name: str) -> str:
    return next(f.metadata.get("doc", "") for f in dataclasses.fields(obj) if f.name == name)


@dataclass(frozen=True, kw_only=True)
class Mode1Gains:
    """Mode 1 (§5.2): x_m,ref = x* + k_p e + k_i sum e T_v, theta_ref = 0, e = x* - x_hat."""

    k_p: float = _g("-", "proportional gain on the error; any sign (the paper preset's tuning is negative)")
    k_i: float = _g("1/s", "integral gain on the error")

    def __post_init__(self) -> None:
        _check(self, "any", "k_p")
        _check(self, ">=0", "k_i")


@dataclass(frozen=True, kw_only=True)
class ForceLoopGains:
    """R_x (E6) and R_Fx (E7) of modes 2 and 3."""

    feedforward: bool = _g("-", "add E6's F_ff = tanh(x*'/v0) k_r(N') N'/r + beta mu_F x*' to R_x (the project's "
                                "reconstruction); false: R_x acts on the measured error alone, as the paper says")
    k_p: float = _g("N/m", "R_x proportional gain")
    k_i: float = _g("N/(m s)", "R_x integral gain (anti-windup bound f_max/k_i)")
    k_d: float = _g("N s/m", "R_x gain on the error rate x*' - x_hat'")
    k_f: float = _g("-", "R_Fx gain: F_x,cmd = F_x* + k_f (F_x* - F'_x)")
    f_max: float = _g("N", "saturation of F_x* (Table 1's force limit)")
    v0: float | None = _g("m/s", "speed scale of the feed-forward's tanh; only with feedforward: true", None)

    def __post_init__(self) -> None:
        _check(self, ">=0", "k_p", "k_d", "k_f")
        _check(self, ">0", "k_i", "f_max")
        if self.feedforward:
            if self.v0 is None:
                raise ParameterError("v0 is missing: feedforward: true needs the tanh speed scale v0 (m/s), e.g. 2e-3")
            _check(self, ">0", "v0")
        elif self.v0 is not None:
            raise ParameterError(f"v0 = {self.v0!r} has no effect with feedforward: false; remove it")


@dataclass(frozen=True, kw_only=True)
class Mode2Gains(ForceLoopGains):
    """Mode 2 (§5.3): the force loop at the fixed tilt whose usable branch peaks at n_target."""

    n_target: float = _g("N", "normal load that fixes the tilt theta_2 (1.9 uN -> 58 deg)")

    def __post_init__(self) -> None:
        super().__post_init__()
        _check(self, ">0", "n_target")


@dataclass(frozen=True, kw_only=True)
class Mode3Gains(ForceLoopGains):
    """Mode 3 (§5.4): the force loop plus the inverse problem over (offset, tilt) with the load constraint."""

    n_star: float = _g("N", "load target N* of the constraint term w_N max(0, N - N*)^2")
    n_max: float = _g("N", "hard load limit of the inverse problem's candidates")
    w_n: float = _g("-", "weight of the load-constraint term")
    w_theta: float = _g("-", "weight of the tilt smoothness term")
    w_x: float = _g("-", "weight of the offset smoothness term")

    def __post_init__(self) -> None:
        super().__post_init__()
        _check(self, ">0", "n_star", "n_max")
        _check(self, ">=0", "w_n", "w_theta", "w_x")
        if np.any(np.asarray(self.n_star, dtype=float) > self.n_max):  # N* = N_max: the top of the Figure-9 grid
            raise ParameterError(f"n_star = {self.n_star!r}: must be at or below n_max = {self.n_max!r}")


GAIN_TYPES = {"mode1": Mode1Gains, "mode2": Mode2Gains, "mode3": Mode3Gains}
Gains = Mode1Gains | Mode2Gains | Mode3Gains


def kind_of(gains: Gains) -> str:
    """The implementation a gains object configures (``mode1`` / ``mode2`` / ``mode3``)."""
    return next(k for k, t in GAIN_TYPES.items() if type(gains) is t)


def load_gains(path: str | Path) -> Gains:
    """A controller gains YAML: ``controller:`` plus every gain of that implementation, strictly."""
    p = resolve_config_path(path)
    raw = load_yaml(p)
    kind = raw.pop("controller", None)
    if kind not in GAIN_TYPES:
        raise ConfigError(f"{p}: 'controller' must be one of {sorted(GAIN_TYPES)}, got {kind!r}")
    return strict_gains(GAIN_TYPES[kind], raw, p, f" of a {kind} controller; a gains file lists every gain")


def strict_gains(cls, raw: dict, path, what: str):
    """``from_dict(cls, raw)`` for the gains file ``path``: unknown keys, types and values are errors naming
    the key and the file; missing keys are named with ``what`` and the required list."""
    try:
        return from_dict(cls, raw)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except TypeError:
        required = [f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING]
        missing = [n for n in required if n not in raw]
        if not missing:
            raise
        raise ConfigError(f"{path}: missing key(s) {missing}{what} ({', '.join(required)})") from None


def preset_path(name: str) -> Path:
    if name not in PRESETS:
        raise UserInputError(f"unknown scripted controller {name!r}: the presets are {sorted(PRESETS)}")
    return config_root() / "controllers" / PRESETS[name]


@functools.lru_cache(maxsize=None)
def load_preset(name: str) -> Gains:
    return load_gains(preset_path(name))


def with_overrides(gains: Gains, overrides: dict, who: str) -> Gains:
    """``gains`` with some fields replaced (constructor keyword arguments). One value per env, as arrays of
    the batch's length, works for k_p, k_i, k_d, k_f and n_star (sweeps, calibration candidates)."""
    if not overrides:
        return gains
    names = [f.name for f in dataclasses.fields(gains)]
    bad = sorted(set(overrides) - set(names))
    if bad:
        raise UserInputError(f"{who}: unknown gain(s) {bad}; a {kind_of(gains)} controller has {', '.join(names)}")
    return dataclasses.replace(gains, **overrides)


def gains_record(gains: Gains) -> dict:
    """Plain form for run records: ``{"controller": kind, gain: value, ...}`` (arrays as lists)."""
    out = {"controller": kind_of(gains)}
    for k, v in to_dict(gains).items():
        out[k] = v.tolist() if isinstance(v, np.ndarray) else v
    return out


__all__ = ["PRESETS", "GAIN_TYPES", "Mode1Gains", "ForceLoopGains", "Mode2Gains", "Mode3Gains", "load_gains",
           "load_preset", "preset_path", "with_overrides", "gains_record", "kind_of"]
