"""The strict config of MagNav-Lumen (``MagNavLumenEnv``): YAML read into frozen dataclasses by the project's
loader (``config.from_dict``: unknown keys are errors naming the closest valid key).

Top-level keys: ``profile`` (P | R, the base plant), ``plant`` (overrides of its fields, as MagNav-v0's),
``drive`` (the y and yaw stages, ``lumen_plant.LumenDriveParams``), ``side`` (the side walls,
``lumen_plant.SideWallParams``), ``task`` (lumen, family, reference, horizon, goal), ``action``, ``observation``
(``lumen_observation.PathObservationParams``), ``reward``, ``termination``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..config import ConfigError, _merge, _set_dotted, from_dict, load_yaml, to_dict
from ..params import ParameterError, PlantParams, profile
from ..physics.lumen_geometry import LUMEN_FAMILIES, Lumen, LumenFamilies, PathReference, load_lumen
from ..physics.lumen_plant import LumenDriveParams, SideWallParams
from .lumen_observation import PathObservationParams


def _f(default, unit, doc=""):
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class LumenTaskParams:
    """Which lumen an episode runs in and what the MO must do there."""

    lumen: Lumen | None = _f(None, "-", "a fixed lumen (centerline, width, branches, target) for every episode; "
                             "None: draw one of ``family`` per episode from the seeded plant stream")
    lumen_file: str | None = _f(None, "-", "a lumen YAML file (top-level key lumen:, lumen_geometry.load_lumen) "
                                "read into ``lumen`` at load time; give lumen or lumen_file, not both")
    family: str = _f("smooth", "-", f"the procedural family drawn per episode when lumen is None: one of "
                     f"{LUMEN_FAMILIES}")
    families: LumenFamilies = field(default_factory=LumenFamilies)
    reference: PathReference = field(default_factory=lambda: PathReference(speed=(0.006, 0.012)))
    horizon: float = _f(24.0, "s", "episode length (truncation)")
    goal_tolerance: float = _f(0.002, "m", "success: the MO within this distance of the goal, the reference's "
                               "last point on the route (route length - reference.margin)")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        if self.family not in LUMEN_FAMILIES:
            raise ParameterError(f"task.family = {self.family!r}: give one of {LUMEN_FAMILIES}")
        self.reference.validate()
        if not (math.isfinite(self.horizon) and 0.1 <= self.horizon <= 600):
            raise ParameterError(f"task.horizon = {self.horizon} s: must be in [0.1, 600] s")
        if not (math.isfinite(self.goal_tolerance) and 0 < self.goal_tolerance <= 0.02):
            raise ParameterError(f"task.goal_tolerance = {self.goal_tolerance} m: must be in (0, 0.02] m "
                                 "(did you pass millimetres?)")


@dataclass(frozen=True)
class LumenActionParams:
    """How a = (a_x, a_y, a_psi, a_theta) in [-1, 1]^4 becomes the four drive setpoints (the only place).

    ``absolute``: (x_m_ref, y_m_ref, psi_ref, theta_ref) = a * (travel, travel, yaw_range, tilt_range).
    ``incremental``: setpoint += a * step per frame, clipped to the same ranges."""

    mode: str = _f("absolute", "-", "'absolute' | 'incremental'")
    travel: float = _f(0.06, "m", "x and y setpoint for a = +-1 (the stages' travel)")
    yaw_range: float = _f(math.pi, "rad", "yaw setpoint for a_psi = +-1")
    tilt_range: float = _f(math.pi / 2, "rad", "tilt setpoint for a_theta = +-1")
    travel_step: float = _f(0.004, "m", "incremental: x and y setpoint change for a = +-1 per frame")
    yaw_step: float = _f(0.267, "rad", "incremental: yaw setpoint change for a_psi = +-1 per frame")
    tilt_step: float = _f(0.267, "rad", "incremental: tilt setpoint change for a_theta = +-1 per frame")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        if self.mode not in ("absolute", "incremental"):
            raise ParameterError(f"action.mode = {self.mode!r}: must be 'absolute' or 'incremental'")
        for k in ("travel", "yaw_range", "tilt_range", "travel_step", "yaw_step", "tilt_step"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"action.{k} = {v}: must be a finite number > 0")
        if self.travel > 0.5:
            raise ParameterError(f"action.travel = {self.travel} m: at most 0.5 m (did you pass millimetres?)")


@dataclass(frozen=True)
class LumenRewardParams:
    """Weights and scales of the named reward terms (``MagNavLumenEnv`` docstring)."""

    tracking_weight: float = _f(1.0, "-", "w_e")
    error_scale: float = _f(1e-3, "m", "e_s")
    normal_weight: float = _f(0.5, "-", "w_N: floor normal force")
    side_weight: float = _f(0.5, "-", "w_S: side-wall load")
    normal_scale: float = _f(1e-6, "N", "N_s in Profile P; multiplied by the profile's force scale")
    action_rate_weight: float = _f(0.1, "-", "w_u")
    normal_limit: float = _f(3e-6, "N", "N_max of the floor (paper T1); x force scale")
    side_limit: float = _f(3e-6, "N", "N_side limit of the side walls (reconstructed: the floor's); x force scale")
    lost_weight: float = _f(10.0, "-", "w_l: per frame not run when the MO is lost (termination)")
    cost_weight: float = _f(0.0, "-", "w_c: weight of the safety cost in the reward")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        for k in ("tracking_weight", "normal_weight", "side_weight", "action_rate_weight", "lost_weight",
                  "cost_weight"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"reward.{k} = {v}: must be >= 0")
        for k in ("error_scale", "normal_scale", "normal_limit", "side_limit"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"reward.{k} = {v}: must be > 0")


@dataclass(frozen=True)
class LumenTerminationParams:
    lost_distance: float = _f(0.02, "m", "lost when the MO is farther than this (x-y) from the magnet")
    initial_theta: float = _f(0.0, "rad", "magnet tilt at reset")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        if not (math.isfinite(self.lost_distance) and 0 < self.lost_distance <= 0.2):
            raise ParameterError(f"termination.lost_distance = {self.lost_distance} m: must be in (0, 0.2] m")
        if not (math.isfinite(self.initial_theta) and abs(self.initial_theta) <= math.pi / 2):
            raise ParameterError(f"termination.initial_theta = {self.initial_theta} rad: must be in [-pi/2, pi/2]")


@dataclass(frozen=True)
class LumenEnvConfig:
    """Everything that defines a MagNav-Lumen environment."""

    profile: str = "P"
    plant: PlantParams = field(default_factory=PlantParams)
    drive: LumenDriveParams = field(default_factory=LumenDriveParams)
    side: SideWallParams = field(default_factory=SideWallParams)
    task: LumenTaskParams = field(default_factory=LumenTaskParams)
    action: LumenActionParams = field(default_factory=LumenActionParams)
    observation: PathObservationParams = field(default_factory=lambda: PathObservationParams(walls="route"))
    reward: LumenRewardParams = field(default_factory=LumenRewardParams)
    termination: LumenTerminationParams = field(default_factory=LumenTerminationParams)


def make_lumen_config(config: LumenEnvConfig | Mapping | str | os.PathLike | None = None,
                      overrides: Mapping[str, Any] | None = None) -> LumenEnvConfig:
    """Resolve a ``LumenEnvConfig`` from a YAML path, a mapping or a config, plus dotted overrides
    (``{"task.family": "arc", "plant.sensor.position_noise": 0.0}``)."""
    if isinstance(config, LumenEnvConfig) and not overrides:
        return config
    if isinstance(config, LumenEnvConfig):
        raw: dict = to_dict(config)
    elif config is None:
        raw = {}
    elif isinstance(config, Mapping):
        raw = json.loads(json.dumps(dict(config), default=list))
    else:
        raw = load_yaml(config)
    for dotted, value in (overrides or {}).items():
        _set_dotted(raw, dotted, value)
    prof = raw.get("profile", "P")
    if not isinstance(prof, str):
        raise ConfigError(f"profile: expected 'P' or 'R', got {prof!r}")
    try:
        base = to_dict(profile(prof))
    except ParameterError as exc:
        raise ConfigError(str(exc)) from None
    raw["profile"] = prof.upper()
    if raw.get("plant") is not None and not isinstance(raw["plant"], Mapping):
        raise ConfigError(f"plant: expected a mapping of plant fields, got {raw['plant']!r}")
    raw["plant"] = _merge(base, raw.get("plant") or {}, "plant")
    if raw.get("observation") is None:
        raw["observation"] = {}
    if isinstance(raw["observation"], Mapping):
        raw["observation"] = {"walls": "route", **raw["observation"]}
    task = raw.get("task")
    if isinstance(task, Mapping) and task.get("lumen_file") is not None:
        if task.get("lumen") is not None:
            raise ConfigError("task: give lumen or lumen_file, not both")
        path = task["lumen_file"]
        if not isinstance(path, str):
            raise ConfigError(f"task.lumen_file: expected a path, got {path!r}")
        raw["task"] = {**task, "lumen": to_dict(load_lumen(path, from_dict(PlantParams, raw["plant"], "plant"))),
                       "lumen_file": None}
    cfg = from_dict(LumenEnvConfig, raw)
    if cfg.observation.walls != "route":
        raise ConfigError("observation.walls = 'lumen': the plant walls the target route's channel only, so the "
                          "wall distances must be the route's; use walls: route")
    if cfg.task.lumen is not None:
        try:
            cfg.task.lumen.check(cfg.plant)
        except ParameterError as exc:
            raise ConfigError(f"task.lumen: {exc}") from None
    return cfg
