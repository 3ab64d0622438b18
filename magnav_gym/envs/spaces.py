"""Action scaling (the only place it lives) and the named observation layout."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np
from gymnasium import spaces

from ..params import ParameterError, UserInputError


def _f(default, unit, doc=""):
    return field(default=default, metadata={"unit": unit, "doc": doc})


RESIDUAL_BASES = ("none", "mode3")


@dataclass(frozen=True)
class ActionParams:
    """How a = (a_x, a_theta) in [-1, 1]^2 becomes the drive setpoints (x_m_ref, theta_ref).

    ``absolute``: x_m_ref = a_x * x_range, theta_ref = a_theta * theta_range.
    ``incremental``: x_m_ref += a_x * x_step, theta_ref += a_theta * theta_step per frame, clipped to the
    ranges (x_step = 4 mm = 0.12 m/s over 1/30 s; theta_step = 8 rad/s over 1/30 s, docs/model.md §5.1 E8).
    Out-of-range actions are clipped to [-1, 1]; NaN or infinite actions raise ``ValueError``.

    ``residual: mode3`` makes the action a correction to the paper's mode 3 (residual RL): the env runs
    ``Mode3`` on what the rig measures (camera, encoders, reference: an absolute-frame observation of its
    own, whatever frame the agent sees) and applies clip(a_mode3 + residual_scale * a, -1, 1), mapped as
    above. ``info``, the action-rate term and the ``prev_action`` entries see that applied action.
    Mode 3 keeps the branch it starts on: start the magnet tilted (``termination.initial_theta``; see
    ``controllers/residual.py``).
    """

    mode: str = _f("absolute", "-", "'absolute' | 'incremental'")
    x_range: float = _f(0.06, "m", "setpoint for a_x = +-1 (= the stage travel)")
    theta_range: float = _f(math.pi / 2, "rad", "setpoint for a_theta = +-1 (F has period pi)")
    x_step: float = _f(0.004, "m", "incremental mode: setpoint change for a_x = 1")
    theta_step: float = _f(8.0 / 30.0, "rad", "incremental mode: setpoint change for a_theta = 1")
    residual: str = _f("none", "-", "'none', or 'mode3': the action is added to mode 3's (residual RL)")
    residual_scale: float = _f(0.5, "-", "residual mode: applied action = clip(a_base + residual_scale * a)")

    def validate(self) -> None:
        if self.mode not in ("absolute", "incremental"):
            raise ParameterError(f"action.mode = {self.mode!r}: must be 'absolute' or 'incremental'")
        if self.residual not in RESIDUAL_BASES:
            raise ParameterError(f"action.residual = {self.residual!r}: must be one of {RESIDUAL_BASES}")
        if not (math.isfinite(self.residual_scale) and 0 < self.residual_scale <= 2):
            raise ParameterError(f"action.residual_scale = {self.residual_scale}: must be in (0, 2]")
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
    raise UserInputError(f"action contains a non-finite value {float(raw[i, j])!r} at index {(i, j)}: "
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
OFFSET_SCALE = 0.01  # m: observation unit of the relative frame's offsets (errors, magnet - MO)
MOTION_SCALE = 0.002  # m: observation unit of the camera's motion over the history frames
OBS_BOUND = 10.0

# What each observation entry is (the kernel in envs/core.py computes entry j from OBS_CODES[j] and its
# argument); "cam" is the camera sample the agent sees (after the latency).
(OBS_X_CAM, OBS_PHI_CAM, OBS_X_M, OBS_THETA_M, OBS_X_REF, OBS_X_REF_DOT, OBS_X_REF_AHEAD, OBS_PREV_AX,
 OBS_PREV_ATH, OBS_ERROR, OBS_X_M_REL, OBS_AHEAD_REL, OBS_CAM_MOTION, OBS_CMD_X_REL, OBS_CMD_TH_REL) = range(15)
FRAMES = ("absolute", "relative")


@dataclass(frozen=True)
class ObservationParams:
    frame: str = _f("absolute", "-", "'absolute' (positions in the world frame: MagNav-v0) or 'relative' "
                    "(positions relative to the camera's MO: errors and offsets only, invariant to where in "
                    "the channel the task happens)")
    preview_frames: tuple[int, ...] = _f((5, 10), "frames", "x* this many frames ahead (0.17 s, 0.33 s)")
    history_frames: tuple[int, ...] = _f((), "frames", "camera motion x_cam(t) - x_cam(t - j frames) for each j")

    def validate(self) -> None:
        if self.frame not in FRAMES:
            raise ParameterError(f"observation.frame = {self.frame!r}: must be one of {FRAMES}")
        for name in ("preview_frames", "history_frames"):
            v = getattr(self, name)
            if any((not isinstance(k, int)) or isinstance(k, bool) or not 0 < k <= 300 for k in v):
                raise ParameterError(f"observation.{name} = {v}: integers in 1..300 (frames)")
            if len(set(v)) != len(v):
                raise ParameterError(f"observation.{name} = {v}: repeated entries")

    @property
    def history_depth(self) -> int:
        return max(self.history_frames, default=0)


def observation_fields(p: ObservationParams) -> tuple[tuple[str, str, float, int, int], ...]:
    """(name, unit, scale, code, argument) of every observation entry; obs[k] = value / scale, float32,
    clipped to +-10. The argument is the preview or history length in frames."""
    history = tuple((f"dx_cam_{j}", "m", MOTION_SCALE, OBS_CAM_MOTION, j) for j in p.history_frames)
    if p.frame == "relative":
        return (
            ("e_cam", "m", OFFSET_SCALE, OBS_ERROR, 0),  # x*(t) - x_cam: the tracking error the camera sees
            ("x_m_rel", "m", OFFSET_SCALE, OBS_X_M_REL, 0),  # magnet x (encoder) - x_cam
            ("theta_m", "rad", ANGLE_SCALE, OBS_THETA_M, 0),  # magnet tilt, encoder
            ("x_ref_dot", "m/s", SPEED_SCALE, OBS_X_REF_DOT, 0),  # reference speed
        ) + tuple((f"ahead_{k}", "m", OFFSET_SCALE, OBS_AHEAD_REL, k) for k in p.preview_frames) + history + (
            ("cmd_x_rel", "m", OFFSET_SCALE, OBS_CMD_X_REL, 0),  # linear-drive setpoint - encoder
            ("cmd_theta_rel", "rad", ANGLE_SCALE, OBS_CMD_TH_REL, 0),  # tilt setpoint - encoder
            ("prev_action_x", "-", 1.0, OBS_PREV_AX, 0),
            ("prev_action_theta", "-", 1.0, OBS_PREV_ATH, 0),
        )
    return (
        ("x_cam", "m", LENGTH_SCALE, OBS_X_CAM, 0),  # camera MO position (noisy, camera rate, latency)
        ("phi_cam", "m", LENGTH_SCALE, OBS_PHI_CAM, 0),  # camera MO rotation times r: rolling distance
        ("x_m", "m", LENGTH_SCALE, OBS_X_M, 0),  # magnet x, encoder
        ("theta_m", "rad", ANGLE_SCALE, OBS_THETA_M, 0),  # magnet tilt, encoder
        ("x_ref", "m", LENGTH_SCALE, OBS_X_REF, 0),  # reference x*(t)
        ("x_ref_dot", "m/s", SPEED_SCALE, OBS_X_REF_DOT, 0),  # reference speed
    ) + tuple((f"x_ref_ahead_{k}", "m", LENGTH_SCALE, OBS_X_REF_AHEAD, k) for k in p.preview_frames) + \
        history + (
        ("prev_action_x", "-", 1.0, OBS_PREV_AX, 0),
        ("prev_action_theta", "-", 1.0, OBS_PREV_ATH, 0),
    )


class ObservationLayout:
    """Names, units and scales of the observation; ``layout.index["x_cam"]`` and ``layout.unscale(obs)``."""

    def __init__(self, p: ObservationParams):
        self.params = p
        self.fields = observation_fields(p)
        self.names = tuple(f[0] for f in self.fields)
        self.units = tuple(f[1] for f in self.fields)
        self.scales = np.array([f[2] for f in self.fields])
        self.codes = np.array([f[3] for f in self.fields], dtype=np.int64)
        self.args = np.array([f[4] for f in self.fields], dtype=np.int64)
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
        if name not in self.index:
            raise KeyError(f"observation has no entry {name!r} (frame {self.params.frame!r}); entries: "
                           f"{', '.join(self.names)}")
        return np.asarray(obs, dtype=np.float64)[..., self.index[name]] * self.scales[self.index[name]]

    def require(self, names, who: str) -> None:
        """Raise a clear error if a controller needs entries this layout lacks."""
        missing = [n for n in names if n not in self.index]
        if missing:
            raise UserInputError(f"{who} needs the observation entries {missing}, which observation.frame = "
                             f"{self.params.frame!r} does not have; use observation.frame: absolute")
