"""Native vector env of MagNav-Lumen over the same batched core: ``gym.make_vec("MagNav-Lumen-v0", num_envs=N,
vectorization_mode="vector_entry_point")``.

Seeding follows Gymnasium's convention and the single env's: ``reset(seed=s)`` seeds sub-env i with s + i, and
an automatic reset of sub-env i draws its episode seed from sub-env i's generator exactly as an unseeded
``MagNavLumenEnv.reset()`` does, so the batch equals N single envs reset with seeds s, s+1, ... and then
unseeded (tested step by step across autoresets).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from gymnasium import spaces

from ..params import UserInputError
from .lumen_config import LumenEnvConfig, make_lumen_config
from .lumen_core import LumenCore
from .spaces import OBS_BOUND
from .vector_env import reset_request

PER_ENV_ATTRS = ("lumens", "rows", "goal")  # one value per sub-env (of the core)


class MagNavLumenVectorEnv(VectorEnv):
    """N MagNav-Lumen envs stepped by one call of the batched plant kernel and one of the feature kernel.

    Arguments are those of ``MagNavLumenEnv`` plus ``num_envs``, ``max_episode_steps`` (``gym.make_vec`` passes
    the registered one) and ``autoreset_mode``: ``NEXT_STEP`` (default: an env that ended is reset by the
    following ``step``, which returns its reset observation with reward 0), ``SAME_STEP`` (reset in the step
    that ended it; the last observation and info in ``info["final_obs"]`` / ``info["final_info"]``) or
    ``DISABLED`` (reset ended envs with ``reset(options={"reset_mask": mask})``).

    ``info`` holds the per-step entries of ``MagNavLumenEnv`` as arrays with Gymnasium's ``_key`` masks;
    ``info["metrics"]`` the ``METRIC_KEYS`` arrays of the envs whose episode ended this step (mask ``_metrics``).
    The episodes' lumens, reference rows and goals: ``get_attr("lumens")``, ``get_attr("rows")``,
    ``get_attr("goal")``.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, config: LumenEnvConfig | dict | str | None = None, *,
                 overrides: dict[str, Any] | None = None, render_mode: str | None = None,
                 max_episode_steps: int | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP):
        if render_mode is not None:
            raise UserInputError("the vector env does not render; use gym.make('MagNav-Lumen-v0', render_mode=...)")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or not 1 <= num_envs <= 100_000:
            raise UserInputError(f"num_envs = {num_envs!r}: an integer in 1..100000")
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise UserInputError(f"autoreset_mode = {autoreset_mode!r}: one of "
                                 f"{[m.value for m in AutoresetMode]}") from None
        self.config = make_lumen_config(config, overrides)
        self.num_envs = int(num_envs)
        self.metadata = dict(self.metadata, autoreset_mode=self.autoreset_mode)
        self.core = c = LumenCore(self.config, self.num_envs)
        if max_episode_steps is not None and int(max_episode_steps) < c.max_frames:
            import warnings

            warnings.warn(f"max_episode_steps = {max_episode_steps} ends episodes before the horizon "
                          f"({c.max_frames} frames)", stacklevel=2)
            c.max_frames = int(max_episode_steps)
        self.single_observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (len(c.layout),), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.layout = c.layout
        self.obs_index = self.layout.index
        self.render_mode = None
        self._rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._needs_reset = np.ones(self.num_envs, dtype=bool)
        self._ones = np.ones(self.num_envs, dtype=bool)

    def _reset_envs(self, idx, seeds) -> None:
        for i, s in zip(idx, seeds):
            if s is not None:
                self._rngs[i] = seeding.np_random(s)[0]
            ep_seed = s if s is not None else int(self._rngs[i].integers(0, 2**63 - 1))
            self.core.reset_env(int(i), ep_seed)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        super().reset(seed=seed if seed is None or isinstance(seed, int) else None)
        seeds, idx, options = reset_request(self.num_envs, seed, options)
        if options:
            raise UserInputError(f"MagNavLumenVectorEnv.reset: no options but reset_mask, got {sorted(options)}")
        self._needs_reset[idx] = True  # stays so if the reset fails
        self._reset_envs(idx, [seeds[i] for i in idx])
        self._autoreset[idx] = False
        self._needs_reset[idx] = False
        infos: dict = {}
        for i in idx.tolist():
            infos = self._add_info(infos, {"state": self.core.state[i].copy()}, i)
        return self.core.last_obs.copy(), infos

    def step(self, actions):
        if self._needs_reset.any():
            bad = np.flatnonzero(self._needs_reset)
            raise RuntimeError(f"sub-env(s) {bad.tolist()[:8]} need a reset before step(): call reset() first "
                               "(and after a failed reset)")
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise RuntimeError(f"autoreset_mode DISABLED: sub-env(s) {np.flatnonzero(self._autoreset).tolist()[:8]} "
                               "ended; reset them with reset(options={'reset_mask': mask}) before stepping")
        skip = self._autoreset.copy() if mode == AutoresetMode.NEXT_STEP else np.zeros(self.num_envs, dtype=bool)
        obs, rew, term, trunc, infos = self.core.step(actions)  # every env; the skipped ones are reset below
        if skip.any():
            idx = np.flatnonzero(skip)
            self._reset_envs(idx, [None] * len(idx))
            obs[idx] = self.core.last_obs[idx]
            rew = np.where(skip, 0.0, rew)
            term, trunc = term & ~skip, trunc & ~skip
        valid = ~skip
        for k in list(infos):
            infos["_" + k] = valid
        done = term | trunc
        if done.any():
            m = self.core.episode_metrics(slice(None))
            infos["metrics"] = {k: np.where(done, v, np.nan) for k, v in m.items()}
            infos["_metrics"] = done
            if mode == AutoresetMode.SAME_STEP:
                idx = np.flatnonzero(done)
                infos["final_obs"] = np.where(done[:, None], obs, np.nan).astype(obs.dtype)
                infos["_final_obs"] = done
                infos["final_info"] = {k: v for k, v in infos.items() if not k.startswith("_") and k != "final_obs"}
                infos["_final_info"] = done
                self._reset_envs(idx, [None] * len(idx))
                obs[idx] = self.core.last_obs[idx]
        self._autoreset = done if mode != AutoresetMode.SAME_STEP else np.zeros(self.num_envs, dtype=bool)
        return obs, rew, term, trunc, infos

    def get_attr(self, name: str) -> tuple[Any, ...]:
        if name in PER_ENV_ATTRS:
            return tuple(getattr(self.core, name))
        for obj in (self, self.core):
            if hasattr(obj, name):
                v = getattr(obj, name)
                return tuple(v for _ in range(self.num_envs))
        raise AttributeError(f"the MagNav-Lumen vector env has no attribute {name!r}")
