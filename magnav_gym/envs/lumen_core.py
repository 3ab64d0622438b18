"""The batched core of MagNav-Lumen: N envs, one ``lumen_plant.advance`` call per step, one path-feature kernel
call per step. ``MagNavLumenEnv`` is this core with N = 1 and ``MagNavLumenVectorEnv`` with N sub-envs, so both
run the same code (the contract is documented in ``MagNavLumenEnv``'s docstring).

Per-env Python work per step: the reference point (a numba scalar function) and the camera noise draw (each
env's own noise stream), so a batch and N single envs with the same episode seeds give the same numbers.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..params import UserInputError, force_scale
from ..physics import lumen_plant as LP
from ..physics.lumen_geometry import Lumen, draw_lumen, path_point, reference_point
from ..physics.reference import REFERENCE_FIELDS
from .core import episode_streams
from .lumen_config import LumenEnvConfig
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

# accumulator columns of the episode metrics
_E2, _EMAX, _N2, _NMAX, _NS2, _NSMAX, _STIME, _CROSS2, _K = range(9)
NOISE_BLOCK = 512  # camera frames of noise drawn at once from an env's noise stream


@nb.njit(cache=True)
def _reference_batch(rows, t, points, tangents, n_points, ds, out):
    """out[i] = (x*, y*, vx*, vy*, s*) of env i at time t[i] on its route (the plant's padded centrelines)."""
    for i in range(rows.shape[0]):
        m = n_points[i]
        x, y, vx, vy, sv = reference_point(rows[i], t[i], points[i, :m], tangents[i, :m], ds[i])
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = vx
        out[i, 3] = vy
        out[i, 4] = sv


# the scalar constants of _post_step (built once per core, each the reference implementation's expression)
(_C_T, _C_SIGMA, _C_TN, _C_NS, _C_SIDE_LIM, _C_LOST_DIST, _C_GOAL_TOL, _C_TRACK_W, _C_TRACK_D, _C_NORMAL_W,
 _C_NORMAL_D, _C_SIDE_W, _C_SIDE_D, _C_RATE_W, _C_LOST_W, _C_COST_W, _C_RES_X, _C_RES_T, _C_BOUND) = range(19)


@nb.njit(cache=True)
def _pre_step(raw, a, command, incremental, rng, step, frame, period, rows, points, tangents, n_points, ds,
              ref_now, ref, npos, block):
    """Before the plant: clip the actions into ``a``, set the drive setpoints, move the frame's start reference
    to ``ref[:, :4]`` and write its end (``ref_now``, ``ref[:, 4:]``). Returns the flat index of the first
    non-finite action (then nothing is changed), else -2 when some env's noise block is used up (the caller
    draws its next block), else -1."""
    n = raw.shape[0]
    for i in range(n):
        for j in range(4):
            if not np.isfinite(raw[i, j]):
                return 4 * i + j
    for i in range(n):
        for j in range(4):
            v = min(max(raw[i, j], -1.0), 1.0)
            a[i, j] = v
            if incremental:
                command[i, j] = min(max(command[i, j] + v * step[j], -rng[j]), rng[j])
            else:
                command[i, j] = v * rng[j]
        m = n_points[i]
        x, y, vx, vy, sv = reference_point(rows[i], (frame[i] + 1) * period, points[i, :m], tangents[i, :m],
                                           ds[i])
        for j in range(4):
            ref[i, j] = ref_now[i, j]
        ref_now[i, 0] = x
        ref_now[i, 1] = y
        ref_now[i, 2] = vx
        ref_now[i, 3] = vy
        ref_now[i, 4] = sv
        for j in range(4):
            ref[i, 4 + j] = ref_now[i, j]
    for i in range(n):
        if npos[i] >= block:
            return -2
    return -1


@nb.njit(cache=True)
def _post_step(s, d, a, prev_action, cam, nblock, npos, goal, route_length, frame, max_frames, acc, along_acc,
               success_acc, ref_now, obs, inv, c, terms, cost, reward, along, cross, flags):
    """After the plant, per env: the camera frame (noise, latency), the reward terms, cost, lost / success /
    end flags, the metric accumulators and the rig's observation entries of ``obs`` (scaled, clipped; the
    path-frame block is the feature kernel's). ``flags`` rows: lost, nonfinite, success, terminated,
    truncated. Returns the number of envs with a finite state (their observation rows are written)."""
    n = s.shape[0]
    T, sigma, bound = c[_C_T], c[_C_SIGMA], c[_C_BOUND]
    rx, rt = c[_C_RES_X], c[_C_RES_T]
    lat = cam.shape[1] - 1
    ncol = obs.shape[1]
    n_ok = 0
    for i in range(n):
        frame[i] += 1
        ok = True
        for j in range(s.shape[1]):
            if not np.isfinite(s[i, j]):
                ok = False
        for j in range(d.shape[1]):
            if not np.isfinite(d[i, j]):
                ok = False
        al = d[i, LP.D_ALONG]
        cr = d[i, LP.D_CROSS]
        along[i] = al
        cross[i] = cr
        if ok:
            n_ok += 1
            for k in range(lat, 0, -1):
                cam[i, k, 0] = cam[i, k - 1, 0]
                cam[i, k, 1] = cam[i, k - 1, 1]
            p = npos[i]
            cam[i, 0, 0] = s[i, LP.S_X] + sigma * nblock[i, p, 0]
            cam[i, 0, 1] = s[i, LP.S_Y] + sigma * nblock[i, p, 1]
            npos[i] = p + 1
        dist_m = math.hypot(s[i, LP.S_X] - s[i, LP.S_X_M], s[i, LP.S_Y] - s[i, LP.S_Y_M])
        lost = (not ok) or dist_m > c[_C_LOST_DIST] or not (al >= 0.0 and al <= route_length[i])
        succ = (not lost) and (math.hypot(s[i, LP.S_X] - goal[i, 0], s[i, LP.S_Y] - goal[i, 1])
                               <= c[_C_GOAL_TOL])
        t_lost = c[_C_LOST_W] * (max_frames - frame[i]) if lost else 0.0
        if ok:
            side_rms = math.sqrt(max(d[i, LP.D_N_SIDE2_INT], 0.0) / T)
            cst = d[i, LP.D_N_EXCESS_INT] / c[_C_TN] + max(0.0, side_rms - c[_C_SIDE_LIM]) / c[_C_NS]
            t_track = c[_C_TRACK_W] * d[i, LP.D_E2_INT] / c[_C_TRACK_D]
            t_normal = c[_C_NORMAL_W] * d[i, LP.D_N2_INT] / c[_C_NORMAL_D]
            t_side = c[_C_SIDE_W] * d[i, LP.D_N_SIDE2_INT] / c[_C_SIDE_D]
            q = 0.0
            for j in range(4):
                e = a[i, j] - prev_action[i, j]
                q += e * e
            t_rate = c[_C_RATE_W] * q
            t_exc = c[_C_COST_W] * cst
        else:
            cst = t_track = t_normal = t_side = t_rate = t_exc = 0.0
        terms[0, i] = t_track
        terms[1, i] = t_normal
        terms[2, i] = t_side
        terms[3, i] = t_rate
        terms[4, i] = t_lost
        terms[5, i] = t_exc
        cost[i] = cst
        reward[i] = ((((t_track + t_normal) + t_side) + t_rate) + t_lost) + t_exc
        if ok:
            acc[i, _E2] += d[i, LP.D_E2_INT]
            acc[i, _EMAX] = max(acc[i, _EMAX], d[i, LP.D_E_MAX])
            acc[i, _N2] += d[i, LP.D_N2_INT]
            acc[i, _NMAX] = max(acc[i, _NMAX], d[i, LP.D_N_MAX])
            acc[i, _NS2] += d[i, LP.D_N_SIDE2_INT]
            acc[i, _NSMAX] = max(acc[i, _NSMAX], d[i, LP.D_N_SIDE_MAX])
            acc[i, _STIME] += d[i, LP.D_SIDE_TIME]
            acc[i, _CROSS2] += cr * cr
            along_acc[i] = al
            # the rig's entries (the path-frame block is written by the feature kernel)
            obs[i, 0] = cam[i, lat, 0]
            obs[i, 1] = cam[i, lat, 1]
            e0, e1, e2, e3 = s[i, LP.S_X_M], s[i, LP.S_Y_M], s[i, LP.S_PSI], s[i, LP.S_THETA_M]
            if rx > 0:
                e0 = np.rint(e0 / rx) * rx
                e1 = np.rint(e1 / rx) * rx
            if rt > 0:
                e2 = np.rint(e2 / rt) * rt
                e3 = np.rint(e3 / rt) * rt
            obs[i, 2] = e0
            obs[i, 3] = e1
            obs[i, 4] = e2
            obs[i, 5] = e3
            for j in range(4):
                obs[i, 6 + j] = ref_now[i, j]
                obs[i, ncol - 4 + j] = prev_action[i, j]
            for j in range(10):
                obs[i, j] = min(max(obs[i, j] * inv[j], -bound), bound)
            for j in range(ncol - 4, ncol):
                obs[i, j] = min(max(obs[i, j] * inv[j], -bound), bound)
        acc[i, _K] += 1.0
        for j in range(4):
            prev_action[i, j] = a[i, j]
        success_acc[i] = succ
        flags[0, i] = lost
        flags[1, i] = not ok
        flags[2, i] = succ
        flags[3, i] = lost or succ
        flags[4, i] = not (lost or succ) and frame[i] >= max_frames
    return n_ok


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


class LumenCore:
    """N MagNav-Lumen envs (``config`` shared). ``reset_env(i, seed)`` starts env i's episode with an episode
    seed; ``step(actions)`` advances every env (ended ones too: the caller resets them)."""

    def __init__(self, config: LumenEnvConfig, n: int):
        self.config = cfg = config
        self.n = n
        pp = cfg.plant
        self.params = LP.LumenPlantParams(pp, cfg.drive, cfg.side)
        self.force_scale = force_scale(pp)
        self.n_limit = cfg.reward.normal_limit * self.force_scale
        self.side_limit = cfg.reward.side_limit * self.force_scale
        self.n_s = cfg.reward.normal_scale * self.force_scale
        packed, lpacked = LP.pack_lumen_batch(self.params, self.n_limit)
        self.packed, self.lpacked = np.repeat(packed, n, axis=0), np.repeat(lpacked, n, axis=0)
        self.tables = LP.force_arrays(pp)
        self.period = pp.control_period
        self.substeps, self.substep = pp.substeps, pp.substep
        self.max_frames = int(round(cfg.task.horizon / self.period))
        self.layout = LumenLayout(cfg.observation)
        self.inv = 1.0 / self.layout.scales
        a = cfg.action
        self.range = np.array([a.travel, a.travel, a.yaw_range, a.tilt_range])
        self.step_size = np.array([a.travel_step, a.travel_step, a.yaw_step, a.tilt_step])
        self.state = LP.initial_state(self.params, n)
        self.command = np.zeros((n, 4))
        self.prev_action = np.zeros((n, 4))
        self.diag = np.zeros((n, len(LP.DIAG_FIELDS)))
        self.ref = np.zeros((n, len(LP.REFERENCE_FIELDS)))
        self.ref_now = np.zeros((n, 5))  # x*, y*, vx*, vy*, s* at the current frame
        self.cam = np.zeros((n, pp.sensor.latency_frames + 1, 2))  # newest first
        self.obs = np.zeros((n, len(self.layout)))
        self.last_obs = np.zeros((n, len(self.layout)), dtype=np.float32)
        self.frame = np.zeros(n, dtype=np.int64)
        self.acc = np.zeros((n, 9))
        self.along = np.zeros(n)
        self.success = np.zeros(n, dtype=bool)
        self.s_start, self.s_goal = np.zeros(n), np.ones(n)
        self.route_length, self.goal = np.ones(n), np.zeros((n, 2))
        self.rows: list = [None] * n
        self.row_arr = np.zeros((n, len(REFERENCE_FIELDS)))
        self._nblock = np.zeros((n, NOISE_BLOCK, 2))
        self._npos = np.zeros(n, dtype=np.int64)
        self.lumens: list = [None] * n
        self.arrays: list = [None] * n
        self.noise: list = [None] * n
        self._fixed = None  # the kernel arrays of a fixed task.lumen, built once
        blank = Lumen().arrays()
        self._plant_lumens = [LP.Lumen(*blank.target())] * n
        self.plant_lumen = LP.LumenBatch.of(self._plant_lumens)
        self.observer = LumenObserver([blank] * n, n, cfg.observation)
        self._incremental = a.mode == "incremental"
        self._all = np.arange(n, dtype=np.int64)
        rw, T, n_s, sens = cfg.reward, self.period, self.n_s, pp.sensor
        consts = {_C_T: T, _C_SIGMA: sens.position_noise, _C_TN: T * n_s, _C_NS: n_s, _C_SIDE_LIM: self.side_limit,
                  _C_LOST_DIST: cfg.termination.lost_distance, _C_GOAL_TOL: cfg.task.goal_tolerance,
                  _C_TRACK_W: -rw.tracking_weight, _C_TRACK_D: T * rw.error_scale**2,
                  _C_NORMAL_W: -rw.normal_weight, _C_NORMAL_D: T * n_s * n_s, _C_SIDE_W: -rw.side_weight,
                  _C_SIDE_D: T * n_s * n_s, _C_RATE_W: -rw.action_rate_weight, _C_LOST_W: -rw.lost_weight,
                  _C_COST_W: -rw.cost_weight, _C_RES_X: sens.encoder_resolution_x,
                  _C_RES_T: sens.encoder_resolution_theta, _C_BOUND: OBS_BOUND}
        self._consts = np.array([float(consts[k]) for k in range(len(consts))])

    # ------------------------------------------------------------------------------------------ reset
    def reset_env(self, i: int, seed: int | None) -> dict:
        """Start env i's episode from episode seed ``seed`` (``core.episode_streams``); returns its reset info."""
        cfg, pp, task = self.config, self.config.plant, self.config.task
        plant_rng, noise_rng = episode_streams(seed)
        if task.lumen is not None:
            if self._fixed is None:
                self._fixed = task.lumen.arrays()
            lumen, arr = task.lumen, self._fixed
        else:
            lumen = draw_lumen(task.family, plant_rng, task.families, pp)
            arr = lumen.arrays()
        tp, tt, tds = arr.target_points, arr.target_tangents, arr.target_ds
        L = arr.target_length
        row = task.reference.draw(plant_rng, L, task.horizon)
        margin = task.reference.margin
        if task.reference.kind == "constant_speed":
            s_end = reference_point(row, task.horizon, tp, tt, tds)[4]
            if s_end < L - margin - 1e-6:
                raise UserInputError(
                    f"the reference reaches s* = {s_end * 1e3:.1f} mm of the route's {L * 1e3:.1f} mm by the horizon "
                    f"{task.horizon} s: raise task.horizon or task.reference.speed")
        self.lumens[i], self.arrays[i], self.rows[i], self.noise[i] = lumen, arr, row, noise_rng
        self._set_plant_lumen(i, LP.Lumen(*arr.target()))
        self.observer.set_lumen(i, arr)
        gx, gy, _, _ = path_point(tp, tt, tds, L - margin)
        self.goal[i] = gx, gy
        r0 = reference_point(row, 0.0, tp, tt, tds)
        x0, y0, s0 = r0[0], r0[1], r0[4]
        _, _, tx, ty = path_point(tp, tt, tds, s0)
        self.route_length[i], self.s_start[i], self.s_goal[i] = L, s0, L - margin
        magnet0 = (x0, y0, math.atan2(ty, tx), cfg.termination.initial_theta)
        self.state[i] = LP.initial_state(self.params, 1, (x0, y0), magnet0)[0]
        self.command[i] = magnet0
        self.prev_action[i] = np.clip(self.command[i] / self.range, -1.0, 1.0)
        self.row_arr[i] = row
        self._nblock[i] = noise_rng.standard_normal((NOISE_BLOCK, 2))
        self._npos[i] = 1
        self.cam[i] = np.array([x0, y0]) + pp.sensor.position_noise * self._nblock[i, 0]
        self.frame[i] = 0
        self.acc[i] = 0.0
        self.along[i] = s0
        self.success[i] = False
        self.diag[i] = 0.0
        self.diag[i, LP.D_X_REF], self.diag[i, LP.D_Y_REF] = x0, y0
        self.ref_now[i] = r0
        self._observe(np.array([i]))
        return {"lumen": lumen, "reference": row.copy(), "goal": self.goal[i].copy(), "state": self.state[i].copy()}

    def _set_plant_lumen(self, i: int, lum: LP.Lumen) -> None:
        self._plant_lumens[i] = lum
        b = self.plant_lumen
        m = lum.n_points
        if m > b.points.shape[1]:
            self.plant_lumen = LP.LumenBatch.of(self._plant_lumens)
            return
        b.points[i, :m], b.tangents[i, :m] = lum.points, lum.tangents
        b.points[i, m:], b.tangents[i, m:] = 0.0, 0.0
        b.n_points[i], b.ds[i], b.half_width[i] = m, lum.ds, lum.half_width

    # ------------------------------------------------------------------------------------------- step
    def apply_actions(self, actions) -> np.ndarray:
        """Clip (N, 4) actions and turn them into the four setpoints (the one place of the scaling)."""
        raw = np.asarray(actions, dtype=np.float64)
        if raw.size != 4 * self.n or raw.ndim not in (1, 2) or raw.shape[-1] != 4:
            raise UserInputError(f"actions must have shape ({self.n}, 4) (a_x, a_y, a_psi, a_theta) per env"
                                 + (" or (4,)" if self.n == 1 else "") + f", got {raw.shape}")
        raw = raw.reshape(self.n, 4)
        bad = np.argwhere(~np.isfinite(raw))
        if len(bad):
            i, j = bad[0]
            raise UserInputError(f"action contains a non-finite value {float(raw[i, j])!r} at index "
                                 f"{(int(i), int(j)) if self.n > 1 else int(j)}: actions must be finite numbers in "
                                 "[-1, 1] (a diverged policy?)")
        a = np.clip(raw, -1.0, 1.0)
        if self.config.action.mode == "incremental":
            self.command[:] = np.clip(self.command + a * self.step_size, -self.range, self.range)
        else:
            self.command[:] = a * self.range
        return a

    def step(self, actions):
        """Advance every env one frame. Returns (obs float32 (N, d), reward (N,), terminated (N,), truncated (N,),
        info dict of (N,) arrays: the reward terms, cost, loads, flags).

        Hot path: one compiled call before the plant (actions, setpoints, references), the plant, one compiled
        call after it (camera, reward terms, cost, flags, metric accumulators, the rig's observation entries),
        the feature kernel; the arithmetic is the reference implementation's, operation for operation (the
        trajectories and observations are identical to it, tests/test_lumen_env.py)."""
        n = self.n
        raw = np.asarray(actions, dtype=np.float64)
        if raw.size != 4 * n or raw.ndim not in (1, 2) or raw.shape[-1] != 4:
            raise UserInputError(f"actions must have shape ({n}, 4) (a_x, a_y, a_psi, a_theta) per env"
                                 + (" or (4,)" if n == 1 else "") + f", got {raw.shape}")
        raw = np.ascontiguousarray(raw.reshape(n, 4))
        a = np.empty((n, 4))
        b = self.plant_lumen
        bad = _pre_step(raw, a, self.command, self._incremental, self.range, self.step_size, self.frame,
                        self.period, self.row_arr, b.points, b.tangents, b.n_points, b.ds, self.ref_now, self.ref,
                        self._npos, NOISE_BLOCK)
        if bad < -1:  # some env's noise block is used up: draw its next one (its own stream), then step
            for i in np.flatnonzero(self._npos >= NOISE_BLOCK):
                self._nblock[i] = self.noise[i].standard_normal((NOISE_BLOCK, 2))
                self._npos[i] = 0
        elif bad >= 0:
            i, j = divmod(bad, 4)
            raise UserInputError(f"action contains a non-finite value {float(raw[i, j])!r} at index "
                                 f"{(int(i), int(j)) if n > 1 else int(j)}: actions must be finite numbers in "
                                 "[-1, 1] (a diverged policy?)")
        LP.advance(self.state, self.command, self.packed, self.lpacked, self.ref, self.tables, self.plant_lumen,
                   self.substeps, self.substep, self.diag)
        terms = np.empty((len(TERMS), n))
        cost, reward = np.empty(n), np.empty(n)
        along, cross = np.empty(n), np.empty(n)
        flags = np.empty((5, n), dtype=np.bool_)  # lost, nonfinite, success, terminated, truncated
        n_ok = _post_step(self.state, self.diag, a, self.prev_action, self.cam, self._nblock, self._npos,
                          self.goal, self.route_length, self.frame, self.max_frames, self.acc, self.along,
                          self.success, self.ref_now, self.obs, self.inv, self._consts, terms, cost, reward,
                          along, cross, flags)
        if n_ok == n:
            self._features(self._all, self.obs)
            self.last_obs[:] = self.obs
        elif n_ok:
            idx = np.flatnonzero(~flags[1])
            o = self.obs[idx]
            self._features(idx, o)
            self.last_obs[idx] = o
        obs = self.last_obs.copy()  # non-finite envs keep their last observation
        d = self.diag.copy()
        info = {f"reward/{k}": terms[j] for j, k in enumerate(TERMS)}
        info.update(cost=cost, normal_force=d[:, LP.D_N], side_force=d[:, LP.D_N_SIDE], regime=d[:, LP.D_REGIME],
                    ref=self.ref_now[:, :2].copy(), along=along, cross=cross, state=self.state.copy(), step_log=d,
                    lost=flags[0], nonfinite=flags[1], success=flags[2])
        return obs, reward, flags[3], flags[4], info

    def _features(self, idx: np.ndarray, out: np.ndarray) -> None:
        """The path-frame block (scaled, clipped) of envs ``idx`` into ``out`` rows (one per env of idx), from
        the camera's delayed x-y and s*; inputs finite (the step's envs with a finite state)."""
        self.observer.compute_unchecked(np.ascontiguousarray(self.cam[:, -1]), np.ascontiguousarray(self.ref_now[:, 4]),
                                        out, idx, self.layout.path_col)

    def _observe(self, idx: np.ndarray) -> None:
        """Write the observation rows of envs ``idx`` into ``last_obs``."""
        sens = self.config.plant.sensor
        s, o = self.state[idx], self.obs[idx]
        xy = self.cam[idx, -1]
        enc = s[:, [LP.S_X_M, LP.S_Y_M, LP.S_PSI, LP.S_THETA_M]]
        rx, rt = sens.encoder_resolution_x, sens.encoder_resolution_theta
        if rx > 0:
            enc[:, :2] = np.round(enc[:, :2] / rx) * rx
        if rt > 0:
            enc[:, 2:] = np.round(enc[:, 2:] / rt) * rt
        o[:, 0:2] = xy
        o[:, 2:6] = enc
        o[:, 6:10] = self.ref_now[idx, :4]
        o[:, -4:] = self.prev_action[idx]
        o *= self.inv  # the path-frame block is overwritten below with its own scaled values
        xy_all = self.cam[:, -1].copy()
        self.observer.compute(xy_all, self.ref_now[:, 4].copy(), o, envs=idx, col0=self.layout.path_col,
                              scaled=True)
        self.last_obs[idx] = np.clip(o, -OBS_BOUND, OBS_BOUND)

    def episode_metrics(self, idx) -> dict[str, np.ndarray]:
        """``METRIC_KEYS`` of envs ``idx``' episodes so far, arrays."""
        a = self.acc[idx]
        k = a[:, _K]
        t = k * self.period
        span = self.s_goal[idx] - self.s_start[idx]
        succ = self.success[idx]
        prog = np.where(succ, 1.0, np.clip((self.along[idx] - self.s_start[idx]) / span, 0.0, 1.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            return {"Er": np.sqrt(a[:, _E2] / t), "ErMax": a[:, _EMAX].copy(),
                    "cross_rms": np.sqrt(a[:, _CROSS2] / np.maximum(k, 1.0)), "In": a[:, _N2].copy(),
                    "NMax": a[:, _NMAX].copy(), "N_rms": np.sqrt(a[:, _N2] / t), "N_side_max": a[:, _NSMAX].copy(),
                    "side_time": a[:, _STIME].copy(), "progress": prog, "success": succ.astype(np.float64),
                    "T": t}
