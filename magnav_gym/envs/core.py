"""The batched environment logic shared by the single env, the Gymnasium vector env and the SB3 VecEnv.

It owns N plants and calls ``physics.plant.advance`` once per control frame for all of them; spaces, action
scaling, the observation, the reward and the episode end are decided here exactly once.

Seeding (one scheme everywhere): an episode seed s gives ``SeedSequence(s).spawn(2)`` -> (plant stream, noise
stream). The plant stream draws the randomised parameters and a random reference, the noise stream the
camera noise, so a Monte Carlo trial is replayed exactly by its seed, and the same seed gives the same
plant to every controller.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .. import metrics as _metrics
from ..config import EnvConfig
from ..metrics import accumulate
from ..params import UserInputError, force_scale
from ..physics import plant as P
from ..physics.forces import force_table
from ..physics.reference import as_row, reference_at
from ..scenarios import apply_perturbation
from . import reward as R
from .reward import frame_terms
from .spaces import (
    OBS_AHEAD_REL,
    OBS_BOUND,
    OBS_CAM_MOTION,
    OBS_CMD_X_REL,
    OBS_ERROR,
    OBS_PHI_CAM,
    OBS_PREV_ATH,
    OBS_PREV_AX,
    OBS_THETA_M,
    OBS_X_CAM,
    OBS_X_M,
    OBS_X_M_REL,
    OBS_X_REF,
    OBS_X_REF_AHEAD,
    OBS_X_REF_DOT,
    ObservationLayout,
    _apply_actions,
    action_limits,
    action_space,
    apply_actions,
    raise_bad_action,
)

NOISE_BLOCK = 512  # frames of camera noise drawn at once per env (same stream for any batch size)


class _CameraNoise:
    """Standard normals per env, drawn in blocks of NOISE_BLOCK frames from each env's own noise stream.

    Gathering one row per env per frame is vectorised; the sequence an env sees depends only on its seed,
    not on the batch size, so the vector env equals N single envs.

    Contract with the compiled step (which reads ``block[i, pos[i]]`` and increments ``pos[i]`` without a
    bounds check): before every step, ``refill`` guarantees ``pos[i] < NOISE_BLOCK`` for every env that
    samples. ``frames_left`` lets it skip the scan: it is a lower bound on the steps left before some
    block runs out, and every draw outside the step (``next``, at a reset) or a new block (``start``)
    invalidates it, so the next ``refill`` scans again. (Before this was kept, a reset drew a frame the
    bound did not count and the kernel read past the block: the camera-noise overrun of 0.1.0.)
    """

    def __init__(self, n: int):
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.block = np.zeros((n, NOISE_BLOCK, 2))
        self.pos = np.zeros(n, dtype=np.int64)
        self.frames_left = 0

    def start(self, i: int, rng: np.random.Generator) -> None:
        self.rngs[i] = rng
        self.block[i] = rng.standard_normal((NOISE_BLOCK, 2))
        self.pos[i] = 0
        self.frames_left = 0

    def _draw_block(self, i: int) -> None:
        self.block[i] = self.rngs[i].standard_normal((NOISE_BLOCK, 2))
        self.pos[i] = 0

    def refill(self, mask: np.ndarray) -> None:
        """Before a step: give every env in ``mask`` (those that draw a frame in it) an unread frame."""
        if self.frames_left > 0:  # no block can run out this frame
            self.frames_left -= 1
            return
        for i in np.flatnonzero((self.pos >= NOISE_BLOCK) & mask):
            self._draw_block(i)
        # every env's pos grows by at most one per step; the bound counts the steps after this one (an env
        # outside ``mask`` left at the end of its block keeps it <= 0, so every step scans until its reset)
        self.frames_left = NOISE_BLOCK - 1 - int(self.pos.max())

    def next(self, idx: np.ndarray) -> np.ndarray:
        """One frame for each env in ``idx`` (at a reset), outside the compiled step."""
        for i in idx[self.pos[idx] >= NOISE_BLOCK]:
            self._draw_block(i)
        pos = self.pos[idx]
        self.pos[idx] = pos + 1
        self.frames_left = 0  # this draw is not in the bound
        return self.block[idx, pos]


def _option(options: dict, key: str, default: float, unit: str, lo: float, hi: float, num_envs: int,
            idx: np.ndarray) -> np.ndarray:
    """A numeric reset option for the envs ``idx``, checked: finite and in [lo, hi] (a clear error names it, its
    unit and range). One number for every env, or a sequence of one per env of the batch (``num_envs`` values,
    read at ``idx``), so that a batch of controllers can start each env where its own controller wants it."""
    if key not in options:
        return np.full(len(idx), float(default))
    v = options[key]
    if isinstance(v, (list, tuple, np.ndarray)):
        a = np.asarray(v)
        if a.shape != (num_envs,) or a.dtype.kind not in "fiu":
            raise UserInputError(f"reset option {key!r}: one number, or one number per env ({num_envs} values); "
                                 f"got {a.dtype} of shape {a.shape}")
        a = a.astype(np.float64)
        if not (np.all(np.isfinite(a)) and np.all(a >= lo) and np.all(a <= hi)):
            raise UserInputError(f"reset option {key!r}: every value must be finite and in [{lo:g}, {hi:g}] {unit}")
        return a[idx]
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v) \
            or not lo <= v <= hi:
        raise UserInputError(f"reset option {key!r} = {v!r} {unit}: must be a finite number in [{lo:g}, {hi:g}] {unit}")
    return np.full(len(idx), float(v))


def episode_streams(seed: int | None) -> tuple[np.random.Generator, np.random.Generator]:
    """(plant rng, noise rng) of an episode seed (``None``: fresh OS entropy)."""
    plant_ss, noise_ss = np.random.SeedSequence(seed).spawn(2)
    return np.random.Generator(np.random.PCG64(plant_ss)), np.random.Generator(np.random.PCG64(noise_ss))


# columns of the per-frame output of _frame_post
_O_REW, _O_TRACK, _O_NORMAL, _O_RATE, _O_LOSTPEN, _O_EXCESS, _O_COST, _O_TERM, _O_TRUNC, _O_LOST, _O_FINITE, \
    _O_N = range(12)


@nb.njit(cache=True)
def _encoder(v, res):
    return v if res <= 0.0 else np.round(v / res) * res


@nb.njit(cache=True)
def _observe_row(out, cam, lat, s, t, ref_row, cmd, prev_a, codes, args, period, inv_scales, enc_res):
    """One observation row in the layout of ``spaces.observation_fields`` (value / scale, clipped).

    cam: (depth, 2) camera samples of this env, newest first; the agent sees ``cam[lat]``."""
    c0 = cam[lat, 0]
    xm = _encoder(s[P.S_X_M], enc_res[0])
    th = _encoder(s[P.S_THETA_M], enc_res[1])
    xr, vr = reference_at(ref_row, t)
    for j in range(codes.shape[0]):
        code = codes[j]
        if code == OBS_X_CAM:
            v = c0
        elif code == OBS_PHI_CAM:
            v = cam[lat, 1]
        elif code == OBS_X_M:
            v = xm
        elif code == OBS_THETA_M:
            v = th
        elif code == OBS_X_REF:
            v = xr
        elif code == OBS_X_REF_DOT:
            v = vr
        elif code == OBS_X_REF_AHEAD:
            v = reference_at(ref_row, t + args[j] * period)[0]
        elif code == OBS_PREV_AX:
            v = prev_a[0]
        elif code == OBS_PREV_ATH:
            v = prev_a[1]
        elif code == OBS_ERROR:
            v = xr - c0
        elif code == OBS_X_M_REL:
            v = xm - c0
        elif code == OBS_AHEAD_REL:
            v = reference_at(ref_row, t + args[j] * period)[0] - xr
        elif code == OBS_CAM_MOTION:
            v = c0 - cam[lat + args[j], 0]
        elif code == OBS_CMD_X_REL:
            v = cmd[0] - xm
        else:  # OBS_CMD_TH_REL
            v = cmd[1] - th
        out[j] = min(max(v * inv_scales[j], -OBS_BOUND), OBS_BOUND)


@nb.njit(cache=True, inline="always")
def _post_one(i, state, diag, a, prev_a, frame, max_frames, lost_distance, period, w, cam, noise, noise_pos,
              sample, sigma, radius, lat, reference, command, codes, args, inv_scales, enc_res, macc, obs, out):
    """Everything after the plant for env i: reward terms, episode end, camera, metrics, observation
    (writes row i only)."""
    d = diag[i]
    s = state[i]
    da2 = (a[i, 0] - prev_a[i, 0]) ** 2 + (a[i, 1] - prev_a[i, 1]) ** 2
    tr, nf, ra, ex, cost = frame_terms(d[P.D_E2_INT], d[P.D_N2_INT], d[P.D_N_EXCESS_INT], da2, period, w)
    lost = abs(s[P.S_X] - s[P.S_X_M]) > lost_distance
    # losing the MO ends the episode: charge the frames it would have run, so ending early never pays
    lp = -w[5] * (max_frames - frame[i]) if lost else 0.0
    rew = tr + nf + ra + lp + ex
    finite = np.isfinite(rew)
    for j in range(s.shape[0]):
        if not np.isfinite(s[j]):
            finite = False
    if sample[i]:  # a new camera frame: shift the buffer (newest first)
        ci = cam[i]
        for k in range(ci.shape[0] - 1, 0, -1):
            ci[k, 0] = ci[k - 1, 0]
            ci[k, 1] = ci[k - 1, 1]
        z0 = noise[i, noise_pos[i], 0]
        z1 = noise[i, noise_pos[i], 1]
        noise_pos[i] += 1
        ci[0, 0] = s[P.S_X] + sigma[i, 0] * z0
        ci[0, 1] = s[P.S_PHI] * radius[i] + sigma[i, 1] * z1
    accumulate(macc[i], d, da2)
    if finite:
        _observe_row(obs[i], cam[i], lat[i], s, frame[i] * period, reference[i], command[i], a[i], codes, args,
                     period, inv_scales, enc_res)
    else:  # keep the env API finite; the state itself is reported in info
        obs[i, :] = 0.0
        rew = 0.0
    o = out[i]
    o[_O_REW] = rew
    o[_O_TRACK] = tr
    o[_O_NORMAL] = nf
    o[_O_RATE] = ra
    o[_O_LOSTPEN] = lp
    o[_O_EXCESS] = ex
    o[_O_COST] = cost
    o[_O_TERM] = 1.0 if (lost or not finite) else 0.0
    o[_O_TRUNC] = 1.0 if frame[i] >= max_frames else 0.0
    o[_O_LOST] = 1.0 if lost else 0.0
    o[_O_FINITE] = 1.0 if finite else 0.0


@nb.njit(cache=True)
def _frame_post(state, diag, a, prev_a, frame, max_frames, lost_distance, period, w, cam, noise, noise_pos,
                sample, sigma, radius, lat, reference, command, codes, args, inv_scales, enc_res, macc, obs, out):
    """``_post_one`` for every env."""
    for i in range(state.shape[0]):
        _post_one(i, state, diag, a, prev_a, frame, max_frames, lost_distance, period, w, cam, noise, noise_pos,
                  sample, sigma, radius, lat, reference, command, codes, args, inv_scales, enc_res, macc, obs,
                  out)


@nb.njit(cache=True, parallel=True)
def _frame_post_parallel(state, diag, a, prev_a, frame, max_frames, lost_distance, period, w, cam, noise,
                         noise_pos, sample, sigma, radius, lat, reference, command, codes, args, inv_scales,
                         enc_res, macc, obs, out):
    """``_frame_post`` over threads (rows are independent) for the large batches of the vector env."""
    for i in nb.prange(state.shape[0]):
        _post_one(i, state, diag, a, prev_a, frame, max_frames, lost_distance, period, w, cam, noise, noise_pos,
                  sample, sigma, radius, lat, reference, command, codes, args, inv_scales, enc_res, macc, obs,
                  out)


# info entries read straight from a column of the post-step output ("o") or the step log ("d")
INFO_COLUMNS = (
    ("reward/tracking", "o", _O_TRACK),
    ("reward/normal_force", "o", _O_NORMAL),
    ("reward/action_rate", "o", _O_RATE),
    ("reward/lost", "o", _O_LOSTPEN),
    ("reward/excess", "o", _O_EXCESS),
    ("cost", "o", _O_COST),
    ("normal_force", "d", P.D_N),
    ("normal_force_max", "d", P.D_N_MAX),
    ("x_ref", "d", P.D_X_REF),
)


@nb.njit(cache=True)
def _step_serial(raw_a, a, command, incremental, limits, state, packed, reference, tdata, tmeta, diag, n_sub,
                 h, frame, prev_a, post):
    """actions -> plant -> post-processing for a small batch in one call (dispatch costs more than the
    work at N = 1). Returns -1, or the flat index of a non-finite action (then nothing has changed)."""
    bad = _apply_actions(raw_a, a, command, incremental, limits)
    if bad >= 0:
        return bad
    for i in range(state.shape[0]):
        P._advance_one(i, state, command, packed, reference, tdata, tmeta, diag, n_sub, h)
        frame[i] += 1
    _frame_post(state, diag, a, prev_a, frame, *post)
    prev_a[:] = a
    return -1


class MagNavCore:
    def __init__(self, config: EnvConfig, num_envs: int):
        self.config = config
        self.num_envs = n = int(num_envs)
        base = config.plant
        self.base_params = base
        self.force_scale = force_scale(base)
        self.n_limit = config.reward.normal_limit * self.force_scale
        self.table = force_table(base)
        self.period = base.control_period
        self.substeps = base.substeps
        self.substep = base.substep
        self._post = None
        self.max_frames = int(math.ceil(config.scenario.horizon / self.period - 1e-9))
        self.layout = ObservationLayout(config.observation)
        self.observation_space = self.layout.space()
        self.action_space = action_space()
        self._base_packed = P.pack_params(base, self.n_limit)
        self.state = np.zeros((n, len(P.STATE_FIELDS)))
        self.packed = np.repeat(self._base_packed[None], n, axis=0)
        self.reference = np.zeros((n, len(P.REFERENCE_FIELDS)))
        self.command = np.zeros((n, 2))
        self.prev_action = np.zeros((n, 2))
        sens = base.sensor
        max_latency = int(config.randomization.upper_bound(base, "sensor.latency_frames"))
        # camera samples (x', r phi') per env, newest first: the latency and the history frames read into it
        self.cam = np.zeros((n, max_latency + config.observation.history_depth + 1, 2))
        self.diag = np.zeros((n, len(P.DIAG_FIELDS)))
        self.frame = np.zeros(n, dtype=np.int64)
        self.params = [base] * n
        self.perturbation: list[dict] = [{} for _ in range(n)]
        self._plant_rng: list[np.random.Generator | None] = [None] * n
        self._noise = _CameraNoise(n)
        self.metrics = _metrics.MetricAccumulator(n, self.period)
        self._radius = np.full(n, base.mo.radius)
        self._sigma = np.zeros((n, 2))  # camera noise of x' and of r phi' (m), per env (sensing randomisation)
        self._lat = np.zeros(n, dtype=np.int64)  # camera latency (frames), per env
        self._set_sensing(np.arange(n), [base] * n)
        self._inv_scales = 1.0 / self.layout.scales
        self._enc_res = np.array([sens.encoder_resolution_x, sens.encoder_resolution_theta])
        self._weights = R.weights(config.reward, self.force_scale)
        self._action_limits = action_limits(config.action)
        self._incremental = config.action.mode == "incremental"
        self._a = np.zeros((n, 2))
        self._lost_distance = config.termination.lost_distance
        self._sample = np.ones(n, dtype=bool)  # envs that take a camera frame this step (see step's skip)
        self._sample_all = True
        self._obs_buf = np.zeros((n, len(self.layout)), dtype=np.float32)
        self._out = np.zeros((n, _O_N))
        self.residual_base = None
        if config.action.residual != "none":
            from ..controllers.residual import ResidualBase

            self.residual_base = ResidualBase(config, n)
            self._base_inv_scales = 1.0 / self.residual_base.layout.scales

    @property
    def max_frames(self) -> int:
        """Frames per episode (the horizon); settable, e.g. to a registered ``max_episode_steps``."""
        return self._max_frames

    @max_frames.setter
    def max_frames(self, value: int) -> None:
        self._max_frames = int(value)
        self._post = None

    def _post_args(self) -> tuple:
        """_frame_post's arguments after (state, diag, a, prev_a, frame); all updated in place, so the
        tuple is built once (rebuilt when max_frames changes)."""
        if self._post is None:
            lay = self.layout
            self._post = (self._max_frames, self._lost_distance, self.period, self._weights, self.cam,
                          self._noise.block, self._noise.pos, self._sample, self._sigma, self._radius, self._lat,
                          self.reference, self.command, lay.codes, lay.args, self._inv_scales, self._enc_res,
                          self.metrics.acc, self._obs_buf, self._out)
        return self._post

    # ------------------------------------------------------------------------------------ reset
    def reset_env(self, i: int, seed: int | None, options: dict | None) -> tuple[np.ndarray, dict]:
        """Reset env i; returns its observation and reset info."""
        obs, infos = self.reset_envs([i], [seed], options)
        return obs[0], infos[0]

    def reset_envs(self, idx, seeds, options: dict | None) -> tuple[np.ndarray, list[dict]]:
        """Reset the envs ``idx`` (seeds: one per env, ``None`` continues its streams); the same options
        for all. Returns their observations (len(idx), L) and reset infos. The per-env part is only what
        each env's own streams decide (its plant and reference); the rest is done for all at once."""
        cfg = self.config
        options = dict(options or {})
        unknown = set(options) - {"perturbation", "reference", "x0", "x_m0", "theta0"}
        if unknown:
            raise UserInputError(f"unknown reset option(s) {sorted(unknown)}; valid: perturbation, reference, "
                             "x0, x_m0, theta0")
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        drive = self.base_params.drive
        n = self.num_envs
        theta0 = _option(options, "theta0", cfg.termination.initial_theta, "rad", -math.pi, math.pi, n, idx)
        x_m0 = _option(options, "x_m0", 0.0, "m", drive.x_min, drive.x_max, n, idx)
        x0 = _option(options, "x0", 0.0, "m", drive.x_min - cfg.termination.lost_distance,
                     drive.x_max + cfg.termination.lost_distance, n, idx)
        if "perturbation" in options:
            pert = options["perturbation"]
            if not isinstance(pert, dict) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                     and math.isfinite(v) for v in pert.values()):
                raise UserInputError(f"reset option 'perturbation' = {pert!r}: a mapping of parameter names to "
                                 "finite numbers, e.g. {'contact.rolling_k0': 1.2e-4}")
            apply_perturbation(self.base_params, dict(pert))  # raises ParameterError (names the field) now
        ref_option = as_row(options["reference"]) if "reference" in options else None
        perts = []
        for k, (i, seed) in enumerate(zip(idx.tolist(), seeds)):
            if seed is not None or self._plant_rng[i] is None:
                self._plant_rng[i], noise_rng = episode_streams(seed)
                self._noise.start(i, noise_rng)
            rng = self._plant_rng[i]
            # draw everything from the plant stream in a fixed order, even when options override it, so
            # the streams of later episodes do not depend on the options
            pert = cfg.randomization.sample(self.base_params, rng)
            ref_row = cfg.scenario.sample(rng)
            if "perturbation" in options:
                pert = dict(options["perturbation"])
            if ref_option is not None:
                ref_row = ref_option
            if pert:
                params = apply_perturbation(self.base_params, pert)
                self.packed[i] = P.pack_params(params, self.n_limit)
            else:
                params = self.base_params
                self.packed[i] = self._base_packed
            self.params[i] = params
            self.perturbation[i] = pert
            self.reference[i] = ref_row
            self.state[i] = P.initial_state(params, 1, x0=x0[k], x_m0=x_m0[k], theta0=theta0[k])[0]
            perts.append(pert)
        self.command[idx] = np.column_stack([x_m0, theta0])
        self.prev_action[idx] = 0.0
        if cfg.action.mode == "absolute":
            self.prev_action[idx] = np.column_stack([x_m0 / cfg.action.x_range, theta0 / cfg.action.theta_range])
        self._set_sensing(idx, [self.params[i] for i in idx.tolist()])
        self.diag[idx] = 0.0
        self.frame[idx] = 0
        self.metrics.reset(idx)
        self._sample_camera(idx)
        if self.residual_base is not None:
            self.residual_base.reset(idx)
        infos = [{"perturbation": dict(pert), "reference": self.reference[i].copy(), "state": self.state[i].copy()}
                 for i, pert in zip(idx.tolist(), perts)]
        return self._observe(idx), infos

    # ------------------------------------------------------------------------------------- step
    def step(self, actions, skip: np.ndarray | None = None):
        """Advance every env one frame. Returns obs, reward, terminated, truncated and ``raw`` = (out, diag,
        state) fresh copies, from which ``batch_info`` / ``row_info`` build the info.

        ``skip`` (bool, (N,)): envs about to be reset (next-step autoreset); their plants are advanced
        but they draw no camera noise, so their streams stay those of a single env.
        """
        self._advance(actions, skip)
        o = self._out.copy()
        terminated = o[:, _O_TERM] != 0.0
        truncated = (o[:, _O_TRUNC] != 0.0) & ~terminated
        return self._obs_buf.copy(), o[:, _O_REW], terminated, truncated, (o, self.diag.copy(), self.state.copy())

    def step_single(self, action):
        """``step`` of a one-env core with Python scalars: (obs, reward, terminated, truncated, info).
        (A single env is dominated by per-call overheads: this path makes no per-entry NumPy calls.)"""
        self._advance(action, None)
        out = self._out[0].copy()
        o = out.tolist()
        terminated = o[_O_TERM] != 0.0
        truncated = o[_O_TRUNC] != 0.0 and not terminated
        info = self._info_row(out, self.diag[0].copy(), self.state[0].copy())
        return self._obs_buf[0].copy(), o[_O_REW], terminated, truncated, info

    def _advance(self, actions, skip: np.ndarray | None) -> None:
        raw_a = np.asarray(actions, dtype=np.float64)
        if raw_a.shape != self.command.shape:
            if self.num_envs == 1 and raw_a.shape == (2,):
                raw_a = raw_a.reshape(1, 2)
            else:
                want = "(2,)" if self.num_envs == 1 else f"({self.num_envs}, 2)"
                raise UserInputError(f"actions have shape {raw_a.shape}, expected {want}: one (a_x, a_theta) pair "
                                 "per env")
        if self.residual_base is not None:
            raw_a = self._residual_actions(raw_a)
        post = self._post_args()
        if skip is None:
            if not self._sample_all:
                self._sample[:] = True
                self._sample_all = True
        else:
            np.logical_not(skip, out=self._sample)
            self._sample_all = False
        self._noise.refill(self._sample)
        if self.num_envs < P.PARALLEL_THRESHOLD:  # one compiled call for the whole step
            bad = _step_serial(raw_a, self._a, self.command, self._incremental, self._action_limits,
                               self.state, self.packed, self.reference, self.table.data, self.table.meta,
                               self.diag, self.substeps, self.substep, self.frame, self.prev_action, post)
            if bad >= 0:
                raise_bad_action(raw_a, bad)
        else:  # the plant in parallel threads, the rest serial
            apply_actions(raw_a, self.command, self.config.action, self._action_limits, out=self._a)
            P.advance(self.state, self.command, self.packed, self.reference, self.table, self.substeps,
                      self.substep, self.diag)
            self.frame += 1
            _frame_post_parallel(self.state, self.diag, self._a, self.prev_action, self.frame, *post)
            self.prev_action[:] = self._a

    def _residual_actions(self, raw_a: np.ndarray) -> np.ndarray:
        """base + scale * a (action.residual): the base controller sees the measurements as they stand
        after the last step (the frame the agent's observation shows)."""
        bad = np.flatnonzero(~np.isfinite(raw_a).reshape(-1))
        if len(bad):  # before the base controller's memory moves on
            raise_bad_action(raw_a, int(bad[0]))
        base = self.residual_base
        obs = self._observe(np.arange(self.num_envs), base.layout, self._base_inv_scales)
        return base.actions(obs, self.command) + base.scale * raw_a

    @staticmethod
    def batch_info(raw) -> dict:
        """The per-step info entries as arrays (N,) (see ``MagNavEnv``'s docstring)."""
        o, d, s = raw
        info = {k: (o if src == "o" else d)[:, col] for k, src, col in INFO_COLUMNS}
        info["regime"] = d[:, P.D_REGIME].astype(np.int64)
        info["state"] = s
        info["step_log"] = d
        info["lost"] = o[:, _O_LOST] != 0.0
        info["nonfinite"] = o[:, _O_FINITE] == 0.0
        return info

    @staticmethod
    def row_info(raw, i: int) -> dict:
        """The same entries as ``batch_info`` for env i, as NumPy scalars."""
        return MagNavCore._info_row(raw[0][i], raw[1][i], raw[2][i])

    @staticmethod
    def _info_row(o: np.ndarray, d: np.ndarray, s: np.ndarray) -> dict:
        # NumPy scalars (np.float64, np.int64, np.bool_), as Gymnasium's own envs and the libraries that read
        # info (torchrl) expect; indexing an array gives them directly
        info = {k: (o if src == "o" else d)[col] for k, src, col in INFO_COLUMNS}
        info["regime"] = np.int64(d[P.D_REGIME])
        info["state"] = s
        info["step_log"] = d
        info["lost"] = o[_O_LOST] != 0.0
        info["nonfinite"] = o[_O_FINITE] == 0.0
        return info

    def episode_metrics(self, idx=slice(None)) -> dict[str, np.ndarray]:
        """``metrics.KEYS`` of the episodes so far (arrays over ``idx``)."""
        return self.metrics.result(idx)

    # -------------------------------------------------------------------------------- sensors
    def _set_sensing(self, idx: np.ndarray, params) -> None:
        for i, p in zip(np.asarray(idx).tolist(), params):
            sens = p.sensor
            self._radius[i] = p.mo.radius
            self._sigma[i] = (sens.position_noise, sens.rotation_noise * p.mo.radius)
            if sens.latency_frames >= self.cam.shape[1] - self.config.observation.history_depth:
                raise UserInputError(f"latency {sens.latency_frames} frames exceeds the camera buffer; randomise "
                                 "sensor.latency_frames only through the config's randomisation")
            self._lat[i] = sens.latency_frames

    def _sample_camera(self, idx: np.ndarray) -> None:
        """A camera frame at reset: the MO has rested there before t = 0, so every buffered frame sees it."""
        z = self._noise.next(idx)
        self.cam[idx, :, 0] = (self.state[idx, P.S_X] + self._sigma[idx, 0] * z[:, 0])[:, None]
        self.cam[idx, :, 1] = (self.state[idx, P.S_PHI] * self._radius[idx] + self._sigma[idx, 1] * z[:, 1])[:, None]

    def observed_camera(self) -> np.ndarray:
        """(N, 2): the camera sample (x', r phi') each env's observation shows (after its latency)."""
        return self.cam[np.arange(self.num_envs), self._lat]

    def _observe(self, idx: np.ndarray, layout: ObservationLayout | None = None,
                 inv_scales: np.ndarray | None = None) -> np.ndarray:
        """Observations of the envs ``idx`` in ``layout`` (default: the env's own)."""
        if layout is None:
            layout, inv_scales = self.layout, self._inv_scales
        obs = np.empty((len(idx), len(layout)), dtype=np.float32)
        for row, i in enumerate(idx):
            _observe_row(obs[row], self.cam[i], self._lat[i], self.state[i], self.frame[i] * self.period,
                         self.reference[i], self.command[i], self.prev_action[i], layout.codes,
                         layout.args, self.period, inv_scales, self._enc_res)
        return obs
