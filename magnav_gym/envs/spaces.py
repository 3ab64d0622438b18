"""Action scaling (the only place it lives) and the named observation layout."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np
from gymnasium import spaces

from ..params import ParameterError


def _f(default, unit, doc=""):
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class ActionParams:
    """How a = (a_x, a_theta) in [-1, 1]^2 becomes the drive setpoints (x_m_ref, theta_ref).

    ``absolute``: x_m_ref = a_x * x_range, theta_ref = a_theta * theta_range.
    ``incremental``: x_m_ref += a_x * x_step, theta_ref += a_theta * theta_step per frame, clipped to the
    ranges (x_step = 4 mm = 0.12 m/s over 1/30 s; theta_step = 8 rad/s over 1/30 s, MODEL.md §5.1 E8).
    Out-of-range actions are clipped to [-1, 1]; NaN or infinite actions raise ``ValueError``.
    """

    mode: str = _f("absolute", "-", "'absolute' | 'incremental'")
    x_range: float = _f(0.06, "m", "setpoint for a_x = +-1 (= the stage travel)")
    theta_range: float = _f(math.pi / 2, "rad", "setpoint for a_theta = +-1 (F has period pi)")
    x_step: float = _f(0.004, "m", "incremental mode: setpoint change for a_x = 1")
    theta_step: float = _f(8.0 / 30.0, "rad", "incremental mode: setpoint change for a_theta = 1")

    def validate(self) -> None:
        if self.mode not in ("absolute", "incremental"):
            raise ParameterError(f"action.mode = {self.mode!r}: must be 'absolute' or 'incremental'")
        for k in ("x_range", "theta_range", "x_step", "theta_step"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"action.{k} = {v}: must be > 0")
        if self.x_range > 1.0:
            raise ParameterError(f"action.x_range = {self.x_range} m: did you pass millimetres?")


def action_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


@nb.njit(cache=True)
def _apply_actions(raw, a, command, incremental, limits):
    """Clip raw actions into ``a`` and update ``command`` in place; -1, or the flat index of the first
    non-finite entry (then nothing is changed). limits = (x_range, theta_range, x_step, theta_step)."""
    n = raw.shape[0]
    for i in range(n):
        for j in range(2):
            if not np.isfinite(raw[i, j]):
                return 2 * i + j
    for i in range(n):
        for j in range(2):
            v = min(max(raw[i, j], -1.0), 1.0)
            a[i, j] = v
            if incremental:
                c = command[i, j] + v * limits[2 + j]
                command[i, j] = min(max(c, -limits[j]), limits[j])
            else:
                command[i, j] = v * limits[j]
    return -1


def action_limits(p: ActionParams) -> np.ndarray:
    return np.array([p.x_range, p.theta_range, p.x_step, p.theta_step])


def apply_actions(actions, command: np.ndarray, p: ActionParams, limits: np.ndarray | None = None,
                  out: np.ndarray | None = None) -> np.ndarray:
    """Clip a (N, 2) action batch to [-1, 1] and turn it into drive setpoints, updating ``command`` in place
    (absolute: x_m_ref = a_x x_range, theta_ref = a_theta theta_range; incremental: command += a * step,
    clipped to the ranges). Returns the clipped actions. NaN or infinite actions raise ``ValueError``
    naming the entry, and leave ``command`` untouched."""
    raw = np.asarray(actions, dtype=np.float64).reshape(command.shape)
    a = np.empty_like(raw) if out is None else out
    lim = action_limits(p) if limits is None else limits
    bad = _apply_actions(raw, a, command, p.mode == "incremental", lim)
    if bad >= 0:
        raise_bad_action(raw, bad)
    return a


def raise_bad_action(raw: np.ndarray, bad: int):
    i, j = divmod(bad, 2)
    raise ValueError(f"action contains a non-finite value {raw[i, j]!r} at index {(i, j)}: "
                     "actions must be finite numbers in [-1, 1] (a diverged policy?)")


def action_for_setpoints(sp: np.ndarray, previous: np.ndarray, p: ActionParams) -> np.ndarray:
    """Inverse of ``setpoints`` (clipped to [-1, 1]): lets scripted controllers speak in physical units."""
    sp = np.asarray(sp, dtype=np.float64)
    if p.mode == "absolute":
        a = sp / np.array([p.x_range, p.theta_range])
    else:
        a = (sp - previous) / np.array([p.x_step, p.theta_step])
    return np.clip(a, -1.0, 1.0)


# ------------------------------------------------------------------------------------ observation
LENGTH_SCALE = 0.02  # m: observation unit of positions
SPEED_SCALE = 0.04  # m/s: observation unit of speeds (peak of the sim preset is 37.8 mm/s)
ANGLE_SCALE = math.pi / 2  # rad
OBS_BOUND = 10.0


@dataclass(frozen=True)
class ObservationParams:
    preview_frames: tuple[int, ...] = _f((5, 10), "frames", "x* this many frames ahead (0.17 s, 0.33 s)")

    def validate(self) -> None:
        if any((not isinstance(k, int)) or k <= 0 for k in self.preview_frames):
            raise ParameterError(f"observation.preview_frames = {self.preview_frames}: positive integers")


def observation_fields(p: ObservationParams) -> tuple[tuple[str, str, float], ...]:
    """(name, unit, scale) of every observation entry; obs[k] = value / scale, float32, clipped to +-10."""
    return (
        ("x_cam", "m", LENGTH_SCALE),  # camera MO position (noisy, camera rate, optional latency)
        ("phi_cam", "m", LENGTH_SCALE),  # camera MO rotation times r: rolling distance (noisy)
        ("x_m", "m", LENGTH_SCALE),  # magnet x, encoder
        ("theta_m", "rad", ANGLE_SCALE),  # magnet tilt, encoder
        ("x_ref", "m", LENGTH_SCALE),  # reference x*(t)
        ("x_ref_dot", "m/s", SPEED_SCALE),  # reference speed
    ) + tuple((f"x_ref_ahead_{k}", "m", LENGTH_SCALE) for k in p.preview_frames) + (
        ("prev_action_x", "-", 1.0),
        ("prev_action_theta", "-", 1.0),
    )


class ObservationLayout:
    """Names, units and scales of the observation; ``layout.index["x_cam"]`` and ``layout.unscale(obs)``."""

    def __init__(self, p: ObservationParams):
        self.fields = observation_fields(p)
        self.names = tuple(f[0] for f in self.fields)
        self.units = tuple(f[1] for f in self.fields)
        self.scales = np.array([f[2] for f in self.fields])
        self.index = {n: i for i, n in enumerate(self.names)}
        self.preview_frames = p.preview_frames

    def __len__(self) -> int:
        return len(self.names)

    def space(self) -> spaces.Box:
        return spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(len(self),), dtype=np.float32)

    def unscale(self, obs: np.ndarray) -> np.ndarray:
        """Physical values (SI) of an observation (..., len(self))."""
        return np.asarray(obs, dtype=np.float64) * self.scales

    def get(self, obs: np.ndarray, name: str):
        """Physical value of one named entry of an observation (or batch)."""
        return np.asarray(obs, dtype=np.float64)[..., self.index[name]] * self.scales[self.index[name]]
