"""MagNav-Lumen-v0: the single Gymnasium environment of issue 23 (a magnet with four axes drags the MO along a 2-D
lumen). The plant is ``physics.lumen_plant`` (one batched step), the path-frame features
``envs.lumen_observation``, the frame ``envs.lumen_render``; this module adds the task around them."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..config import to_dict
from ..params import UserInputError, force_scale
from ..physics import lumen_plant as LP
from ..physics.lumen_geometry import draw_lumen, path_point, reference_point
from .core import episode_streams
from .lumen_config import LumenEnvConfig, make_lumen_config
from .lumen_observation import LumenObserver, PathLayout, PathObservationParams
from .spaces import ANGLE_SCALE, LENGTH_SCALE, OBS_BOUND, SPEED_SCALE

TERMS = ("tracking", "normal_force", "side_wall", "action_rate", "lost", "excess")
METRIC_KEYS = ("Er", "ErMax", "cross_rms", "In", "NMax", "N_rms", "N_side_max", "side_time", "progress",
               "success", "T")
METRIC_UNITS = {"Er": "m", "ErMax": "m", "cross_rms": "m", "In": "N^2 s", "NMax": "N", "N_rms": "N",
                "N_side_max": "N", "side_time": "s", "progress": "-", "success": "-", "T": "s"}

# the rig's own entries, before the path-frame features: (name, unit, scale, doc)
_HEAD = (("x_cam", "m", LENGTH_SCALE, "camera x of the MO (noise, latency)"),
         ("y_cam", "m", LENGTH_SCALE, "camera y of the MO (noise, latency)"),
         ("x_m", "m", LENGTH_SCALE, "x stage, linear encoder"),
         ("y_m", "m", LENGTH_SCALE, "y stage, linear encoder"),
         ("psi_m", "rad", math.pi, "magnet yaw, rotary encoder (multi-turn)"),
         ("theta_m", "rad", ANGLE_SCALE, "magnet tilt, rotary encoder"),
         ("x_ref", "m", LENGTH_SCALE, "reference point x"),
         ("y_ref", "m", LENGTH_SCALE, "reference point y"),
         ("vx_ref", "m/s", SPEED_SCALE, "reference velocity x"),
         ("vy_ref", "m/s", SPEED_SCALE, "reference velocity y"))
_TAIL = tuple((f"prev_action_{k}", "-", 1.0, "the last (clipped) action") for k in ("x", "y", "psi", "theta"))


class LumenLayout:
    """Names, units, scales and ``index`` of the observation (obs = value / scale, clipped to +-10)."""

    def __init__(self, p: PathObservationParams):
        self.path = PathLayout(p)
        rows = list(_HEAD) + [(n, u, float(s), d) for n, u, s, d in zip(self.path.names, self.path.units,
                                                                         self.path.scales, self.path.docs)]
        rows += list(_TAIL)
        self.path_col = len(_HEAD)
        self.names = tuple(r[0] for r in rows)
        self.units = tuple(r[1] for r in rows)
        self.scales = np.array([r[2] for r in rows])
        self.docs = tuple(r[3] for r in rows)
        self.index = {n: i for i, n in enumerate(self.names)}

    def __len__(self) -> int:
        return len(self.names)

    def unscale(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs, dtype=np.float64) * self.scales

    def table(self) -> str:
        lines = ["| Num | Name | Meaning | Unit | Scale |", "|-----|------|---------|------|-------|"]
        lines += [f"| {j} | {n} | {d} | {u} | {s:g} |"
                  for j, (n, u, s, d) in enumerate(zip(self.names, self.units, self.scales, self.docs))]
        return "\n".join(lines)


_DOC = r"""
    ## Description

    The MO (a 1 mm-radius magnetic silicone sphere) lies on the floor of a fluid-filled 2-D lumen: a channel of
    width w around a centreline that bends and may branch (``physics.lumen_geometry``). A 20 mm cubic magnet
    under the floor is moved in x and y (travel +-60 mm), turned in yaw psi about the vertical and tilted by theta
    about its own horizontal axis (theta as MagNav-v0's theta_m when psi = 0), each by a DC-motor drive
    (docs/model.md §7). The task: bring the MO along the target route (the main centreline, or into the target
    branch of a Y-junction) following a reference point that moves along it, with little load on the floor (N)
    and on the side walls (N_side). The plant is ``physics.lumen_plant.lumen_plant_step``: it walls the MO in the
    target route's channel only (the other branches of a junction have no walls of their own there yet).

    Frames: world x, y horizontal, z up; SI units. One step = one camera frame (30 Hz by default).

    ## Action Space

    ``Box(-1, 1, (4,), float32)``, mapped in ``MagNavLumenEnv._apply`` (the only place) to drive setpoints:

    | Num | Action  | absolute mode (default)              | incremental mode (``action.mode``)       |
    |-----|---------|--------------------------------------|------------------------------------------|
    | 0   | a_x     | x_m_ref = a_x * 0.06 m               | x_m_ref += a_x * 4 mm per step           |
    | 1   | a_y     | y_m_ref = a_y * 0.06 m               | y_m_ref += a_y * 4 mm per step           |
    | 2   | a_psi   | psi_ref = a_psi * pi rad             | psi_ref += a_psi * 0.267 rad per step    |
    | 3   | a_theta | theta_ref = a_theta * pi/2 rad       | theta_ref += a_theta * 0.267 rad per step|

    (ranges: ``action.travel``, ``yaw_range``, ``tilt_range``; incremental setpoints are clipped to them).
    The cubic magnet turned by pi about z and tilted by theta is the magnet tilted by -theta: every pose is
    reachable with psi in [-pi/2, pi/2], so a yaw range of pi never forces a whole turn.
    Out-of-range actions are clipped to [-1, 1]; NaN or infinite actions raise ``UserInputError`` (a
    ``ValueError``) and change nothing.

    ## Observation Space

    ``Box(-10, 10, (n,), float32)``, each entry = physical value / scale (clipped); index by name with
    ``env.unwrapped.obs_index``; ``env.unwrapped.layout.unscale(obs)`` gives SI. The camera model is MagNav-v0's,
    implemented here for x-y: one sample per frame of the true MO position plus Gaussian noise of sigma
    ``plant.sensor.position_noise`` (5e-5 m) per axis, seen ``plant.sensor.latency_frames`` frames late, the noise
    from the episode's own noise stream (``core.episode_streams``); encoders exact unless
    ``plant.sensor.encoder_resolution_x`` / ``_theta`` (quantisation, also used for y and psi). The path-frame
    entries (``lumen_observation``, with ``walls: route``) are computed from the camera's x-y, i.e. they carry its
    noise and latency. Default layout (``observation.lookahead`` changes the look-ahead rows):

{table}

    The true state, N, N_side and the regime are hidden (they are in ``info``).

    ## Rewards

    ``r = tracking + normal_force + side_wall + action_rate + lost + excess``, integrals over the physics
    substeps of the frame (T_c the control period; N_s = ``reward.normal_scale`` x the profile's force scale):

    * ``tracking = -1.0 * (1/T_c) int (|p* - p| / 1 mm)^2 dt`` (2-D distance to the reference point)
    * ``normal_force = -0.5 * (1/T_c) int (N / N_s)^2 dt`` (floor)
    * ``side_wall = -0.5 * (1/T_c) int (N_side / N_s)^2 dt`` (side walls)
    * ``action_rate = -0.1 * |a_k - a_{k-1}|^2``
    * ``lost = -10 * (frames left in the horizon)``, once, when the MO is lost (``reward.lost_weight``)
    * ``excess = -w_c * cost`` (``reward.cost_weight``, 0 by default)

    Each term is in ``info["reward/<name>"]``. ``info["cost"]`` = (1/T_c) int max(0, N - N_max) dt / N_s +
    max(0, N_side_rms - N_side_max) / N_s, with N_max = ``reward.normal_limit`` (3 uN) and N_side_max =
    ``reward.side_limit`` (3 uN); the side-wall part uses the frame's RMS side load N_side_rms =
    sqrt((1/T_c) int N_side^2 dt), since the plant logs no side-wall excess integral.

    ## Starting State

    A lumen per episode (``task.lumen``, or one of ``task.family`` drawn from the plant stream), a reference row
    s*(t) along its target route (``task.reference``, ``lumen_geometry.PathReference``); the MO at rest on the
    floor at the reference's first point p(s*(0)), the magnet under it, yawed along the route's tangent there,
    tilted ``termination.initial_theta``, drives at rest. No parameter randomisation yet.

    ## Episode End

    * Termination, success: the MO within ``task.goal_tolerance`` (2 mm) of the goal p(L - margin), the
      reference's last point (``info["success"]``).
    * Termination, lost (``info["lost"]``): the MO farther than ``termination.lost_distance`` (20 mm, x-y) from
      the magnet, or outside the lumen (beyond either open end of the route, s < 0 or s > L), or a non-finite
      state (``info["nonfinite"]``).
    * Truncation: the horizon (``task.horizon``; each registered id's ``max_episode_steps`` equals it).

    ``info["metrics"]`` at the end (``lumen_env.METRIC_KEYS``): Er (RMS 2-D distance to the reference, over the
    substeps), ErMax, cross_rms (RMS of the signed cross-track distance at the frame ends), In = int N^2 dt,
    NMax, N_rms, N_side_max, side_time (time with side contact), progress (the MO's arc length from its start
    to the goal, in [0, 1]), success (1.0 / 0.0), T.

    ## Info

    ``reward/<term>``, ``cost``, ``normal_force``, ``side_force``, ``regime``, ``ref`` (x*, y*), ``along``,
    ``cross`` (the MO's arc length and signed cross-track on the route), ``state`` (``lumen_plant.STATE_FIELDS``),
    ``step_log`` (the row of ``lumen_plant.DIAG_FIELDS``), ``lost``, ``nonfinite``, ``success``. ``reset`` returns
    ``lumen`` (the episode's ``lumen_geometry.Lumen``), ``reference`` (the s*(t) row), ``goal`` and ``state``.

    ## Registered tasks

    | id | lumen (``configs/lumen_tasks/``) | steps |
    |----|----------------------------------|-------|
    | MagNav-Lumen-v0 | random smooth curves, curvature radius >= 10-25 mm, 60-110 mm long | 720 |
    | MagNav-Lumen-Arc-v0 | circular arcs, R 15-40 mm, 60-180 deg, either way | 720 |
    | MagNav-Lumen-SBend-v0 | sine S-bends, 2-3 bends | 720 |
    | MagNav-Lumen-Branch-v0 | Y-junctions, target main or branch drawn per episode | 720 |
    | MagNav-Lumen-Straight-v0 | straight lumens along x, 60-100 mm | 720 |

    All: constant-speed reference 6-12 mm/s from 4 mm after the route's start to 4 mm before its end, 24 s.

    ## Arguments

    ```python
    import gymnasium as gym, magnav_gym
    env = gym.make("MagNav-Lumen-v0")
    env = gym.make("MagNav-Lumen-v0", config="configs/lumen_tasks/arc.yaml")   # strict YAML (LumenEnvConfig)
    env = gym.make("MagNav-Lumen-v0", overrides={"task.family": "sbend", "plant.sensor.position_noise": 0.0})
    env = gym.make("MagNav-Lumen-v0", overrides={"task.lumen": {"centerline": [[-0.04, 0], [0.04, 0]],
                                                                "width": 0.004}})   # a fixed lumen
    ```

    ``render_mode="rgb_array"``: ``lumen_render.render_lumen_frame`` (walls, centrelines, route, MO by regime,
    magnet footprint and axes, force arrow, reference, load gauges).

    ## Version History

    * v0: initial release. Not yet (issue 23): a native vector env (``vector_entry_point``), the paper's
      modes 2 and 3 generalised to the path and the MPPI baseline (mode 1 is ``controllers.lumen_modes``),
      parameter randomisation and latency randomisation per episode, the side walls of the non-target
      branches (the plant has one channel), speed benchmarks of this env.
    """


class MagNavLumenEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, config: LumenEnvConfig | dict | str | None = None, *,
                 overrides: dict[str, Any] | None = None, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise UserInputError(f"render_mode {render_mode!r} is not supported; use 'rgb_array' or None")
        self.config = cfg = make_lumen_config(config, overrides)
        self.render_mode = render_mode
        pp = cfg.plant
        self.params = LP.LumenPlantParams(pp, cfg.drive, cfg.side)
        self.force_scale = force_scale(pp)
        self.n_limit = cfg.reward.normal_limit * self.force_scale
        self.side_limit = cfg.reward.side_limit * self.force_scale
        self._n_s = cfg.reward.normal_scale * self.force_scale
        self._packed, self._lpacked = LP.pack_lumen_batch(self.params, self.n_limit)
        self._tables = LP.force_arrays(pp)
        self.period = pp.control_period
        self.substeps, self.substep = pp.substeps, pp.substep
        self.max_frames = int(round(cfg.task.horizon / self.period))
        self.metadata = dict(self.metadata, render_fps=round(pp.sensor.camera_rate))
        self.layout = LumenLayout(cfg.observation)
        self.obs_index = self.layout.index
        self._inv = 1.0 / self.layout.scales
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (len(self.layout),), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        a = cfg.action
        self._range = np.array([a.travel, a.travel, a.yaw_range, a.tilt_range])
        self._step = np.array([a.travel_step, a.travel_step, a.yaw_step, a.tilt_step])
        lat = pp.sensor.latency_frames
        self.cam = np.zeros((lat + 1, 2))
        self._obs = np.zeros((1, len(self.layout)))
        self._diag = np.zeros((1, len(LP.DIAG_FIELDS)))
        self._ref = np.zeros((1, len(LP.REFERENCE_FIELDS)))
        self._observer: LumenObserver | None = None
        self._fixed = None  # the kernel arrays of a fixed task.lumen, built at the first reset
        self._needs_reset = True

    @property
    def clocks(self) -> dict[str, float]:
        return {"control_period": self.period, "substep": self.substep, "substeps": self.substeps,
                "horizon": self.config.task.horizon}

    def resolved_config(self) -> dict:
        return to_dict(self.config)

    # ------------------------------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._needs_reset = True
        if options:
            raise UserInputError(f"MagNavLumenEnv.reset: no options are supported yet, got {sorted(options)}")
        cfg, pp = self.config, self.config.plant
        # an unseeded reset continues the env's seeded generator (reset(seed=s) then reset() replays)
        ep_seed = seed if seed is not None else int(self.np_random.integers(0, 2**63 - 1))
        plant_rng, self._noise_rng = episode_streams(ep_seed)
        task = cfg.task
        if task.lumen is not None:
            if self._fixed is None:
                self._fixed = task.lumen.arrays()
            self.lumen, arr = task.lumen, self._fixed
        else:
            self.lumen = draw_lumen(task.family, plant_rng, task.families, pp)
            arr = self.lumen.arrays()
        self.arrays = arr
        self._plant_lumen = LP.LumenBatch.of(LP.Lumen(*arr.target()))
        self._tp, self._tt, self._tds = arr.target_points, arr.target_tangents, arr.target_ds
        self.route_length = L = arr.target_length
        self.row = task.reference.draw(plant_rng, L, task.horizon)
        margin = task.reference.margin
        if task.reference.kind == "constant_speed":
            s_end = reference_point(self.row, task.horizon, self._tp, self._tt, self._tds)[4]
            if s_end < L - margin - 1e-6:
                raise UserInputError(
                    f"the reference reaches s* = {s_end * 1e3:.1f} mm of the route's {L * 1e3:.1f} mm by the horizon "
                    f"{task.horizon} s: raise task.horizon or task.reference.speed")
        gx, gy, _, _ = path_point(self._tp, self._tt, self._tds, L - margin)
        self.goal = np.array([gx, gy])
        x0, y0, _, _, s0 = reference_point(self.row, 0.0, self._tp, self._tt, self._tds)
        _, _, tx, ty = path_point(self._tp, self._tt, self._tds, s0)
        self._s_start, self._s_goal = s0, L - margin
        magnet0 = (x0, y0, math.atan2(ty, tx), cfg.termination.initial_theta)
        self.state = LP.initial_state(self.params, 1, (x0, y0), magnet0)
        self.command = np.array([magnet0], dtype=np.float64)
        self.prev_action = np.clip(self.command[0] / self._range, -1.0, 1.0)
        sigma = pp.sensor.position_noise
        self.cam[:] = np.array([x0, y0]) + sigma * self._noise_rng.standard_normal(2)
        if self._observer is None:
            self._observer = LumenObserver(arr, 1, cfg.observation)
        else:
            self._observer.set_lumen(0, arr)
        self._limit = self.max_frames
        steps = getattr(self.spec, "max_episode_steps", None) if self.spec is not None else None
        if steps and steps < self.max_frames:
            import warnings

            if not getattr(self, "_warned", False):
                self._warned = True
                warnings.warn(f"max_episode_steps = {steps} ends episodes before the horizon ({self.max_frames} "
                              f"frames): pass max_episode_steps={self.max_frames} to gym.make", stacklevel=2)
            self._limit = steps
        self.frame = 0
        self._acc = np.zeros(9)  # e2, emax, N2, Nmax, Nside2, Nside_max, side_time, cross2, frames
        self._along = s0
        self._success = False
        self._diag[:] = 0.0
        self._diag[0, LP.D_X_REF], self._diag[0, LP.D_Y_REF] = x0, y0
        self._ref_now = reference_point(self.row, 0.0, self._tp, self._tt, self._tds)
        obs = self._observe()
        self._needs_reset = False
        return obs, {"lumen": self.lumen, "reference": self.row.copy(), "goal": self.goal.copy(),
                     "state": self.state[0].copy()}

    def _apply(self, action) -> np.ndarray:
        """Clip the action and turn it into the four setpoints (the one place of the scaling)."""
        raw = np.asarray(action, dtype=np.float64)
        if raw.shape not in ((4,), (1, 4)):
            raise UserInputError(f"action must have shape (4,) (a_x, a_y, a_psi, a_theta), got {raw.shape}")
        raw = raw.reshape(4)
        bad = np.flatnonzero(~np.isfinite(raw))
        if bad.size:
            raise UserInputError(f"action contains a non-finite value {float(raw[bad[0]])!r} at index "
                                 f"{int(bad[0])}: actions must be finite numbers in [-1, 1] (a diverged policy?)")
        a = np.clip(raw, -1.0, 1.0)
        if self.config.action.mode == "incremental":
            self.command[0] = np.clip(self.command[0] + a * self._step, -self._range, self._range)
        else:
            self.command[0] = a * self._range
        return a

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (and after an episode ended or a reset failed)")
        a = self._apply(action)
        cfg, rw = self.config, self.config.reward
        t1 = (self.frame + 1) * self.period
        r0, r1 = self._ref_now, reference_point(self.row, t1, self._tp, self._tt, self._tds)
        self._ref[0] = r0[:4] + r1[:4]
        self._ref_now = r1
        LP.advance(self.state, self.command, self._packed, self._lpacked, self._ref, self._tables,
                   self._plant_lumen, self.substeps, self.substep, self._diag)
        self.frame += 1
        s, d, T = self.state[0], self._diag[0], self.period
        nonfinite = not (np.all(np.isfinite(s)) and np.all(np.isfinite(d)))
        if not nonfinite:
            self.cam[1:] = self.cam[:-1].copy()
            self.cam[0] = s[[LP.S_X, LP.S_Y]] + cfg.plant.sensor.position_noise * self._noise_rng.standard_normal(2)
        # reward terms (module docstring)
        n_s = self._n_s
        terms = {
            "tracking": -rw.tracking_weight * d[LP.D_E2_INT] / (T * rw.error_scale**2),
            "normal_force": -rw.normal_weight * d[LP.D_N2_INT] / (T * n_s * n_s),
            "side_wall": -rw.side_weight * d[LP.D_N_SIDE2_INT] / (T * n_s * n_s),
            "action_rate": -rw.action_rate_weight * float(np.sum((a - self.prev_action) ** 2)),
        }
        side_rms = math.sqrt(max(d[LP.D_N_SIDE2_INT], 0.0) / T) if not nonfinite else 0.0
        cost = d[LP.D_N_EXCESS_INT] / (T * n_s) + max(0.0, side_rms - self.side_limit) / n_s
        along, cross = d[LP.D_ALONG], d[LP.D_CROSS]
        dist_m = math.hypot(s[LP.S_X] - s[LP.S_X_M], s[LP.S_Y] - s[LP.S_Y_M])
        lost = nonfinite or dist_m > cfg.termination.lost_distance or not (0.0 <= along <= self.route_length)
        success = (not lost) and math.hypot(s[LP.S_X] - self.goal[0], s[LP.S_Y] - self.goal[1]) <= \
            cfg.task.goal_tolerance
        terms["lost"] = -rw.lost_weight * (self.max_frames - self.frame) if lost else 0.0
        terms["excess"] = -rw.cost_weight * cost
        terms = {k: np.float64(0.0 if nonfinite and k != "lost" else v) for k, v in terms.items()}
        reward = float(sum(terms.values()))
        if not nonfinite:
            acc = self._acc
            acc[0] += d[LP.D_E2_INT]
            acc[1] = max(acc[1], d[LP.D_E_MAX])
            acc[2] += d[LP.D_N2_INT]
            acc[3] = max(acc[3], d[LP.D_N_MAX])
            acc[4] += d[LP.D_N_SIDE2_INT]
            acc[5] = max(acc[5], d[LP.D_N_SIDE_MAX])
            acc[6] += d[LP.D_SIDE_TIME]
            acc[7] += cross * cross
            self._along = along
            obs = self._observe()
        else:
            obs = self._last_obs.copy()
        self._acc[8] += 1
        self.prev_action = a
        self._success = bool(success)
        terminated = bool(lost or success)
        truncated = (not terminated) and self.frame >= self.max_frames
        info = {f"reward/{k}": v for k, v in terms.items()}
        info.update(cost=np.float64(cost), normal_force=np.float64(d[LP.D_N]), side_force=np.float64(d[LP.D_N_SIDE]),
                    regime=np.float64(d[LP.D_REGIME]), ref=np.array([r1[0], r1[1]]), along=np.float64(along),
                    cross=np.float64(cross), state=s.copy(), step_log=d.copy(), lost=bool(lost),
                    nonfinite=bool(nonfinite), success=bool(success))
        if terminated or truncated or self.frame >= self._limit:
            # the registered time limit (gym.make's TimeLimit) may cut before the horizon: metrics there too
            info["metrics"] = self.episode_metrics()
            self._needs_reset = terminated or truncated
        return obs, reward, terminated, truncated, info

    def _observe(self) -> np.ndarray:
        sens = self.config.plant.sensor
        s, o = self.state[0], self._obs[0]
        xy = self.cam[-1]
        enc = s[[LP.S_X_M, LP.S_Y_M, LP.S_PSI, LP.S_THETA_M]].copy()
        rx, rt = sens.encoder_resolution_x, sens.encoder_resolution_theta
        if rx > 0:
            enc[:2] = np.round(enc[:2] / rx) * rx
        if rt > 0:
            enc[2:] = np.round(enc[2:] / rt) * rt
        r = self._ref_now
        o[0:2] = xy
        o[2:6] = enc
        o[6:10] = r[:4]
        o[-4:] = self.prev_action
        o[:] *= self._inv  # the path-frame block is overwritten below with its own scaled values
        self._observer.compute(xy[None, :], np.array([r[4]]), self._obs, col0=self.layout.path_col, scaled=True)
        self._last_obs = np.clip(o, -OBS_BOUND, OBS_BOUND).astype(np.float32)
        return self._last_obs.copy()

    def episode_metrics(self) -> dict:
        """``METRIC_KEYS`` of the episode so far (NumPy scalars)."""
        a = self._acc
        k = max(a[8], 1.0)
        t = a[8] * self.period
        span = self._s_goal - self._s_start
        prog = 1.0 if self._success else float(np.clip((self._along - self._s_start) / span, 0.0, 1.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            return {"Er": np.float64(math.sqrt(a[0] / t) if t > 0 else np.nan), "ErMax": np.float64(a[1]),
                    "cross_rms": np.float64(math.sqrt(a[7] / k)), "In": np.float64(a[2]),
                    "NMax": np.float64(a[3]), "N_rms": np.float64(math.sqrt(a[2] / t) if t > 0 else np.nan),
                    "N_side_max": np.float64(a[5]), "side_time": np.float64(a[6]),
                    "progress": np.float64(prog), "success": np.float64(self._success), "T": np.float64(t)}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .lumen_render import render_lumen_frame

        if self._observer is None:
            raise RuntimeError("call reset() before render()")
        s, d, p = self.state[0], self._diag[0], self.config.plant
        return render_lumen_frame(
            lumen=self.arrays, mo_xy=s[[LP.S_X, LP.S_Y]], magnet=s[[LP.S_X_M, LP.S_Y_M, LP.S_PSI, LP.S_THETA_M]],
            force=d[[LP.D_F_MX, LP.D_F_MY, LP.D_F_MZ]], normal_force=d[LP.D_N], side_force=d[LP.D_N_SIDE],
            ref_xy=self._ref_now[:2], n_limit=self.n_limit, side_limit=self.side_limit,
            force_scale=1e-6 * self.force_scale, radius=p.mo.radius, magnet_side=p.magnet.side_z,
            regime=int(d[LP.D_REGIME]), t=s[LP.S_T], t_max=self.config.task.horizon)


MagNavLumenEnv.__doc__ = _DOC.replace("{table}", "\n".join(
    "    " + line for line in LumenLayout(PathObservationParams(walls="route")).table().splitlines()))
