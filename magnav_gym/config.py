"""Typed configuration: YAML read into frozen dataclasses by a strict loader.

* An unknown key is an error that names it, suggests the closest valid key and lists the valid ones.
* Values are type-checked against the dataclass annotations; no ``eval`` anywhere. PyYAML reads ``1e-6``
  (no dot) as a string under YAML 1.1; the loader resolves it as a float.
* ``profile:`` picks the base plant (``P`` or ``R``), ``scenario:`` a preset; the ``plant:`` and
  ``scenario:`` mappings then override single fields of that base.
* ``to_dict`` gives the resolved config back (``env.unwrapped.config``), and ``write_run_record`` stores it
  with package versions and seeds beside results.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import os
import platform
import re
import sys
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .fileio import atomic_write_text  # noqa: F401 - re-exported (older imports)
from .params import ParameterError, PlantParams, UserInputError, profile
from .scenarios import RandomizationParams, ScenarioParams, scenario
from .envs.reward import RewardParams
from .envs.spaces import ActionParams, ObservationParams


class ConfigError(UserInputError):
    """A config file or mapping is wrong; the message names the key and the fix."""


@dataclass(frozen=True)
class TerminationParams:
    lost_distance: float = field(default=0.02, metadata={
        "unit": "m", "doc": "terminate when |x - x_m| exceeds it: the magnet has lost the MO (docs/model.md §5.7)"})
    initial_theta: float = field(default=0.0, metadata={"unit": "rad", "doc": "magnet tilt at reset"})

    def validate(self) -> None:
        if not (math.isfinite(self.lost_distance) and self.lost_distance > 0):
            raise ParameterError(f"termination.lost_distance = {self.lost_distance} m: must be > 0")


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines a MagNav environment."""

    profile: str = "P"
    plant: PlantParams = field(default_factory=PlantParams)
    scenario: ScenarioParams = field(default_factory=ScenarioParams)
    randomization: RandomizationParams = field(default_factory=RandomizationParams)
    action: ActionParams = field(default_factory=ActionParams)
    observation: ObservationParams = field(default_factory=ObservationParams)
    reward: RewardParams = field(default_factory=RewardParams)
    termination: TerminationParams = field(default_factory=TerminationParams)

    def __post_init__(self) -> None:
        self.scenario.validate()
        self.randomization.validate(self.plant)
        self.action.validate()
        self.observation.validate()
        self.reward.validate()
        self.termination.validate()


# --------------------------------------------------------------------------------------------- yaml
class _Loader(yaml.SafeLoader):
    pass


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)$"),
    list("-+0123456789"),
)


def config_root() -> Path:
    """The YAML configs shipped with the package (``magnav_gym.configs``; the repository's ``configs/`` in
    an editable install)."""
    from importlib import resources

    try:
        return Path(str(resources.files("magnav_gym.configs")))
    except ModuleNotFoundError:  # a source tree that is not installed
        return Path(__file__).resolve().parent.parent / "configs"


def resolve_config_path(path: str | os.PathLike) -> Path:
    """``path`` if it exists; else, for a relative path inside the shipped configs (``configs/env/mc.yaml``
    or ``env/mc.yaml``), the shipped file, so the README's examples work from any folder."""
    p = Path(path)
    if p.is_file() or p.is_absolute():
        return p
    parts = p.parts[1:] if p.parts and p.parts[0] == "configs" else p.parts
    shipped = config_root().joinpath(*parts) if parts else None
    return shipped if shipped is not None and shipped.is_file() else p


# What a YAML file may ask this process to hold: its size (the shipped configs are < 60 kB) and its values once
# its aliases are expanded (ten nested aliases of ten make 10^10 values from a few hundred bytes, and every
# consumer of a config walks the expanded tree).
MAX_YAML_BYTES = 4 * 2**20
MAX_YAML_VALUES = 10**6


def read_yaml(path: str | os.PathLike, loader=None):
    """The data of a YAML file (any top level), read with the config loader (or ``loader``, another
    SafeLoader subclass) and checked: UTF-8 text, at most
    ``MAX_YAML_BYTES``, not nested too deep, no recursive alias, at most ``MAX_YAML_VALUES`` values once its
    aliases are expanded. Anything else is a ``ConfigError`` naming the file."""
    from .fileio import read_text_file

    p = Path(path)
    text = read_text_file(p, MAX_YAML_BYTES, error=ConfigError,
                          too_big="a YAML file of this project may have; pass the config file itself",
                          not_text="a config is a YAML text file: save it as UTF-8")
    try:
        data = yaml.load(text, Loader=loader or _Loader)  # noqa: S506 - SafeLoader subclasses
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{p}: nested too deeply to be a config; pass the config file itself") from None
    _check_expansion(p, data)
    return data


def _check_expansion(p: Path, data) -> None:
    # values counted as the tree a consumer walks (an alias counts as a copy); iterative, memoised by identity
    size: dict[int, int] = {}
    stack, open_ = [(data, False)], set()
    while stack:
        node, done = stack.pop()
        if not isinstance(node, (list, dict)):
            continue
        key = id(node)
        children = list(node.keys()) + list(node.values()) if isinstance(node, dict) else node
        if done:
            open_.discard(key)
            size[key] = 1 + sum(size.get(id(c), 1) for c in children)
            if size[key] > MAX_YAML_VALUES:
                raise ConfigError(f"{p}: its aliases expand to more than {MAX_YAML_VALUES} values; write the values "
                                  "out (a config of this project holds a few hundred)")
            continue
        if key in size:
            continue
        if key in open_:
            raise ConfigError(f"{p}: a recursive alias (a value that contains itself); write the values out")
        open_.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in children if isinstance(c, (list, dict)) and id(c) not in size)


def load_yaml(path: str | os.PathLike) -> dict:
    p = resolve_config_path(path)
    if not p.is_file():
        raise ConfigError(f"config file {str(p)!r} not found (cwd {os.getcwd()}; shipped configs in "
                          f"{config_root()}); pass an existing .yaml path")
    data = read_yaml(p)
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{p}: the top level must be a mapping of keys, got {type(data).__name__}")
    return dict(data)


# ---------------------------------------------------------------------------------- strict builder
def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp))


# Any number in a config beyond this magnitude is refused at load: no quantity of this model (SI units:
# forces ~1e-6 N, lengths ~1e-2 m, magnetisation ~1e6 A/m) or weight of its reward comes near it, and past it
# sums overflow (reward.normal_weight: 1e308 turned every reward into -inf / nan).
ABSURD = 1e12
# ... and any number nearer 0 than this, but not 0: no quantity of the model comes near it either, and its square
# underflows to 0 in the kernels, which then divide by zero (reward.error_scale: 1e-200 did).
TINY = 1e-100


def _check_number(v, path: str, allow_inf: bool):
    if isinstance(v, float) and math.isnan(v):
        raise ConfigError(f"{path} = nan: not a number; give a finite value")
    if isinstance(v, float) and math.isinf(v):
        if allow_inf:
            return v
        raise ConfigError(f"{path} = {v}: must be finite")
    if abs(v) > ABSURD:
        raise ConfigError(f"{path} = {v!r}: beyond any sensible value (|value| <= {ABSURD:g} in SI units); "
                          "check the units and the exponent")
    if v != 0 and abs(v) < TINY:
        raise ConfigError(f"{path} = {v!r}: nearer 0 than any sensible value (0 or |value| >= {TINY:g} in SI units; "
                          "its square underflows to 0); check the units and the exponent")
    return v


def _coerce(tp, value, path: str, allow_inf: bool = False):
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        if dataclasses.is_dataclass(value) and isinstance(value, tp):
            return value
        return from_dict(tp, value, path)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(inner[0], value, path, allow_inf)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{path}[{i}]", allow_inf) for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{path}: expected {len(args)} values, got {len(value)}: {value!r}")
        return tuple(_coerce(a, v, f"{path}[{i}]", allow_inf) for i, (a, v) in enumerate(zip(args, value)))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true/false, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            if isinstance(value, str):
                try:
                    number = float(value)
                except ValueError:
                    number = None
                if number is not None:
                    return _check_number(number, path, allow_inf)
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        return _check_number(float(value), path, allow_inf)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return _check_number(int(value), path, False)
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return _check_number(value, path, False)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    raise ConfigError(f"{path}: unsupported field type {_type_name(tp)}")


def from_dict(cls, data, path: str = ""):
    """Build dataclass ``cls`` from a mapping, rejecting unknown keys and wrong types."""
    label = path or cls.__name__
    if not isinstance(data, Mapping):
        raise ConfigError(f"{label}: expected a mapping of {cls.__name__} fields, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    for key in data:
        if key not in names:
            close = difflib.get_close_matches(str(key), names, n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"unknown config key {(path + '.' if path else '') + str(key)!r}.{hint} "
                              f"Valid keys of {label}: {', '.join(names)}")
    kwargs = {k: _coerce(hints[k], v, f"{path + '.' if path else ''}{k}", k in _inf_fields(cls))
              for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        raise ConfigError(f"{label}: {exc}") from None


def _inf_fields(cls) -> frozenset[str]:
    """Fields whose default is infinite (``inf`` there means "none": no filter, no upper clip), where a config
    may say ``.inf`` too; every other number must be finite."""
    out = set()
    for f in dataclasses.fields(cls):
        d = f.default
        vals = d if isinstance(d, tuple) else (d,)
        if any(isinstance(v, float) and math.isinf(v) for v in vals):
            out.add(f.name)
    return frozenset(out)


def to_dict(obj) -> Any:
    """Plain (YAML/JSON-ready) form of a config dataclass."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [to_dict(v) for v in obj]
    return obj


def _merge(base: dict, over: Mapping, path: str) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(out.get(k), dict) and not isinstance(v, Mapping):
            raise ConfigError(f"{path}.{k}: expected a mapping of fields, got {v!r}")
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v, f"{path}.{k}")
        else:
            out[k] = v
    return out


def _set_dotted(d: dict, dotted: str, value) -> None:
    parts = dotted.split(".")
    cur = d
    for part in parts[:-1]:
        nxt = cur.get(part)
        if not isinstance(nxt, dict):
            nxt = {}
            cur[part] = nxt
        cur = nxt
    cur[parts[-1]] = value


def make_config(config: EnvConfig | Mapping | str | os.PathLike | None = None, *, profile_name: str | None = None,
                scenario_name: str | None = None, overrides: Mapping[str, Any] | None = None) -> EnvConfig:
    """Resolve an ``EnvConfig`` from a YAML path, a mapping or an EnvConfig, plus named presets and dotted
    overrides (``{"reward.normal_weight": 1.0, "plant.sensor.latency_frames": 1}``)."""
    if isinstance(config, EnvConfig) and profile_name is None and scenario_name is None and not overrides:
        return config
    if isinstance(config, EnvConfig):
        raw: dict = to_dict(config)
        # a named preset replaces the resolved part of an EnvConfig (in a YAML or mapping, the part's keys
        # are overrides on the preset instead)
        if scenario_name is not None:
            raw.pop("scenario", None)
        if profile_name is not None:
            raw.pop("plant", None)
    elif config is None:
        raw = {}
    elif isinstance(config, Mapping):
        raw = json.loads(json.dumps(dict(config), default=list))  # deep copy of plain data
    else:
        raw = load_yaml(config)
    for dotted, value in (overrides or {}).items():
        _set_dotted(raw, dotted, value)
    prof = profile_name or raw.get("profile", "P")
    if not isinstance(prof, str):
        raise ConfigError(f"profile: expected 'P' or 'R', got {prof!r}")
    try:
        base_plant = to_dict(profile(prof))
    except ParameterError as exc:
        raise ConfigError(str(exc)) from None
    scen = scenario_name
    if scen is None and isinstance(raw.get("scenario"), str):
        scen = raw["scenario"]
        raw.pop("scenario")
    try:
        base_scen = to_dict(scenario(scen or "mc"))
    except ParameterError as exc:
        raise ConfigError(str(exc)) from None
    raw["profile"] = prof.upper()
    for part in ("plant", "scenario"):
        if raw.get(part) is not None and not isinstance(raw[part], Mapping):
            raise ConfigError(f"{part}: expected a mapping of {part} fields (or a preset name for scenario), "
                              f"got {raw[part]!r}")
    raw["plant"] = _merge(base_plant, raw.get("plant") or {}, "plant")
    raw["scenario"] = _merge(base_scen, raw.get("scenario") or {}, "scenario")
    return from_dict(EnvConfig, raw)


# ------------------------------------------------------------------------------------- provenance
def versions() -> dict[str, str]:
    from importlib import metadata

    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for pkg in ("magnav-gym", "numpy", "scipy", "numba", "gymnasium", "stable-baselines3", "torch"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


def write_run_record(directory: str | os.PathLike, config: EnvConfig, seeds: Any, extra: Mapping | None = None) -> Path:
    """``run.yaml`` beside the results: resolved config, versions, seeds, command line."""
    rec = {"config": to_dict(config), "versions": versions(), "seeds": seeds, "argv": sys.argv}
    if extra:
        rec.update(dict(extra))
    path = Path(directory) / "run.yaml"
    atomic_write_text(path, yaml.safe_dump(rec, sort_keys=False))
    return path
