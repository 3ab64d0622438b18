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

import numpy as np

from .. import metrics as _metrics
from ..config import EnvConfig
from ..params import force_scale
from ..physics import plant as P
from ..physics.contact import REGIME_NAMES
from ..physics.forces import force_table
from ..scenarios import apply_perturbation, reference_batch
from . import reward as R
from .spaces import ObservationLayout, action_space, check_actions, setpoints

NOISE_BLOCK = 512  # frames of camera noise drawn at once per env (same stream for any batch size)


class _CameraNoise:
    """Standard normals per env, drawn in blocks of NOISE_BLOCK frames from each env's own noise stream.

    Gathering one row per env per frame is vectorised; the sequence an env sees depends only on its seed,
    not on the batch size, so the vector env equals N single envs.
    """

    def __init__(self, n: int):
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.block = np.zeros((n, NOISE_BLOCK, 2))
        self.pos = np.zeros(n, dtype=np.int64)
        self._rows = np.arange(n)

    def start(self, i: int, rng: np.random.Generator) -> None:
        self.rngs[i] = rng
        self.block[i] = rng.standard_normal((NOISE_BLOCK, 2))
        self.pos[i] = 0

    def next(self, idx: np.ndarray) -> np.ndarray:
        pos = self.pos[idx]
        for j in np.flatnonzero(pos == NOISE_BLOCK):
            i = idx[j]
            self.block[i] = self.rngs[i].standard_normal((NOISE_BLOCK, 2))
            self.pos[i] = 0
            pos[j] = 0
        self.pos[idx] = pos + 1
        return self.block[idx, pos]


def episode_streams(seed: int | None) -> tuple[np.random.Generator, np.random.Generator]:
    """(plant rng, noise rng) of an episode seed (``None``: fresh OS entropy)."""
    plant_ss, noise_ss = np.random.SeedSequence(seed).spawn(2)
    return np.random.Generator(np.random.PCG64(plant_ss)), np.random.Generator(np.random.PCG64(noise_ss))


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
        self.camera = np.zeros((n, 2))  # last camera sample (x', phi')
        self.camera_prev = np.zeros((n, 2))
        self.diag = np.zeros((n, len(P.DIAG_FIELDS)))
        self.frame = np.zeros(n, dtype=np.int64)
        self.params = [base] * n
        self.perturbation: list[dict] = [{} for _ in range(n)]
        self._plant_rng: list[np.random.Generator | None] = [None] * n
        self._noise = _CameraNoise(n)
        self.metrics = _metrics.MetricAccumulator(n, self.period)
        self._radius = np.full(n, base.mo.radius)
        sens = base.sensor
        self._sigma = np.array([sens.position_noise, sens.rotation_noise * base.mo.radius])
        self._latency = sens.latency_frames
        self._preview_t0 = np.concatenate(([0.0], np.array(config.observation.preview_frames, float))) * self.period
        self._all = np.arange(n)

    # ------------------------------------------------------------------------------------ reset
    def reset_env(self, i: int, seed: int | None, options: dict | None) -> tuple[np.ndarray, dict]:
        cfg = self.config
        options = dict(options or {})
        unknown = set(options) - {"perturbation", "reference", "x0", "x_m0", "theta0"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; valid: perturbation, reference, "
                             "x0, x_m0, theta0")
        if seed is not None or self._plant_rng[i] is None:
            self._plant_rng[i], noise_rng = episode_streams(seed)
            self._noise.start(i, noise_rng)
        rng = self._plant_rng[i]
        # draw everything from the plant stream in a fixed order, even when options override it, so the
        # streams of later episodes do not depend on the options
        pert = cfg.randomization.sample(self.base_params, rng)
        ref_row = cfg.scenario.sample(rng)
        if "perturbation" in options:
            pert = dict(options["perturbation"])
        if "reference" in options:
            ref_row = np.asarray(options["reference"], dtype=float).reshape(len(P.REFERENCE_FIELDS))
        if pert:
            params = apply_perturbation(self.base_params, pert)
            self.packed[i] = P.pack_params(params, self.n_limit)
        else:
            params = self.base_params
            self.packed[i] = self._base_packed
        self.params[i] = params
        self._radius[i] = params.mo.radius
        self.perturbation[i] = pert
        self.reference[i] = ref_row
        theta0 = float(options.get("theta0", cfg.termination.initial_theta))
        x_m0 = float(options.get("x_m0", 0.0))
        self.state[i] = P.initial_state(params, 1, x0=float(options.get("x0", 0.0)), x_m0=x_m0,
                                        theta0=theta0)[0]
        self.command[i] = (x_m0, theta0)
        self.prev_action[i] = 0.0
        if cfg.action.mode == "absolute":
            self.prev_action[i] = (x_m0 / cfg.action.x_range, theta0 / cfg.action.theta_range)
        self.diag[i] = 0.0
        self.frame[i] = 0
        self.metrics.reset(i)
        self._sample_camera(np.array([i]))
        self.camera_prev[i] = self.camera[i]
        info = {"perturbation": dict(pert), "reference": ref_row.copy(), "state": self.state[i].copy()}
        return self._observe(np.array([i]))[0], info

    # ------------------------------------------------------------------------------------- step
    def step(self, actions, skip: np.ndarray | None = None):
        """Advance every env one frame. Returns obs, reward, terminated, truncated, batched info.

        ``skip`` (bool, (N,)): envs about to be reset (next-step autoreset); their plants are advanced
        but they draw no camera noise, so their streams stay those of a single env.
        """
        a = check_actions(np.reshape(actions, (self.num_envs, 2)))
        self.command = setpoints(a, self.command, self.config.action)
        P.advance(self.state, self.command, self.packed, self.reference, self.table, self.substeps,
                  self.substep, self.diag)
        self.frame += 1
        terms, cost = R.reward_terms(self.diag, a, self.prev_action, self.period, self.config.reward,
                                     self.force_scale)
        rew = R.total(terms)
        finite = np.isfinite(self.state).all(axis=1) & np.isfinite(rew)
        lost = np.abs(self.state[:, P.S_X] - self.state[:, P.S_XM]) > self.config.termination.lost_distance
        terminated = lost | ~finite
        truncated = (self.frame >= self.max_frames) & ~terminated
        all_idx = self._all
        self.camera_prev[:] = self.camera
        self._sample_camera(all_idx if skip is None else np.flatnonzero(~skip))
        self.metrics.update(self.diag, a, self.prev_action)
        self.prev_action = a
        obs = self._observe(all_idx)
        if not finite.all():  # keep the last finite observation; the state itself is reported in info
            bad = ~finite
            obs[bad] = 0.0
            rew = np.where(bad, 0.0, rew)
        info = {f"reward/{k}": v for k, v in terms.items()}
        info.update({
            "cost": cost,
            "normal_force": self.diag[:, P.D_N].copy(),
            "normal_force_max": self.diag[:, P.D_NMAX].copy(),
            "regime": self.diag[:, P.D_REG].astype(np.int64),
            "x_ref": self.diag[:, P.D_XREF].copy(),
            "state": self.state.copy(),
            "step_log": self.diag.copy(),
            "lost": lost,
            "nonfinite": ~finite,
        })
        return obs, rew, terminated, truncated, info

    def episode_metrics(self, idx=slice(None)) -> dict[str, np.ndarray]:
        """``metrics.KEYS`` of the episodes so far (arrays over ``idx``)."""
        return self.metrics.result(idx)

    # -------------------------------------------------------------------------------- sensors
    def _sample_camera(self, idx: np.ndarray) -> None:
        z = self._noise.next(idx)
        self.camera[idx, 0] = self.state[idx, P.S_X] + self._sigma[0] * z[:, 0]
        self.camera[idx, 1] = self.state[idx, P.S_PHI] * self._radius[idx] + self._sigma[1] * z[:, 1]

    def _encoders(self, idx: np.ndarray) -> np.ndarray:
        enc = self.state[idx][:, [P.S_XM, P.S_TH]]
        s = self.base_params.sensor
        if s.encoder_resolution_x > 0:
            enc[:, 0] = np.round(enc[:, 0] / s.encoder_resolution_x) * s.encoder_resolution_x
        if s.encoder_resolution_theta > 0:
            enc[:, 1] = np.round(enc[:, 1] / s.encoder_resolution_theta) * s.encoder_resolution_theta
        return enc

    def _observe(self, idx: np.ndarray) -> np.ndarray:
        cam = self.camera_prev[idx] if self._latency else self.camera[idx]
        t = self.frame[idx] * self.period
        n = len(idx)
        k = len(self._preview_t0) - 1
        raw = np.empty((n, len(self.layout)))
        raw[:, 0:2] = cam
        raw[:, 2:4] = self._encoders(idx)
        times = t[:, None] + self._preview_t0[None, :]
        xs, vs = reference_batch(self.reference[idx], times)
        raw[:, 4] = xs[:, 0]
        raw[:, 5] = vs[:, 0]
        raw[:, 6:6 + k] = xs[:, 1:]
        raw[:, 6 + k:] = self.prev_action[idx]
        return np.clip(raw / self.layout.scales, -10.0, 10.0).astype(np.float32)

    def true_state(self, i: int) -> dict[str, float]:
        d = dict(zip(P.STATE_FIELDS, self.state[i].tolist()))
        d["regime_name"] = REGIME_NAMES[int(self.diag[i, P.D_REG])]
        return d
