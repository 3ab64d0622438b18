"""Native vector env over the same plant step: ``gym.make_vec("MagNav-v0", num_envs=N,
vectorization_mode="vector_entry_point")``, and an SB3 ``VecEnv`` for training on the batch.

Seeding follows Gymnasium's convention: ``reset(seed=s)`` seeds sub-env i with s + i, so the batch equals N
single envs reset with seeds s, s+1, ... (tested step by step).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..config import EnvConfig, make_config
from .core import MagNavCore


class MagNavVectorEnv(VectorEnv):
    """N MagNav-v0 envs stepped by one call of the batched plant kernel (next-step autoreset).

    Arguments are those of ``MagNavEnv`` plus ``num_envs``. ``info`` holds the per-step entries of
    ``MagNavEnv`` as arrays of shape (N,) (with Gymnasium's ``_key`` masks); ``info["metrics"]`` holds
    ``metrics.KEYS`` arrays for the envs whose episode ended this step (mask ``_metrics``).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, config: EnvConfig | dict | str | None = None, *,
                 profile: str | None = None, scenario: str | None = None,
                 overrides: dict[str, Any] | None = None, render_mode: str | None = None,
                 max_episode_steps: int | None = None):
        if render_mode is not None:
            raise ValueError("the vector env does not render; use gym.make('MagNav-v0', render_mode=...)")
        self.config = make_config(config, profile_name=profile, scenario_name=scenario, overrides=overrides)
        self.num_envs = int(num_envs)
        if self.num_envs < 1:
            raise ValueError(f"num_envs = {num_envs}: need at least 1")
        self.core = MagNavCore(self.config, self.num_envs)
        if max_episode_steps is not None:  # gym.make_vec passes the registered limit
            self.core.max_frames = min(self.core.max_frames, int(max_episode_steps))
        self.single_observation_space = self.core.observation_space
        self.single_action_space = self.core.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.layout = self.core.layout
        self.obs_index = self.layout.index
        self.render_mode = None
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._obs = np.zeros((self.num_envs, len(self.layout)), dtype=np.float32)
        self._ones = np.ones(self.num_envs, dtype=bool)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        super().reset(seed=seed if seed is None or isinstance(seed, int) else None)
        if seed is None or isinstance(seed, int):
            seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        else:
            if len(seed) != self.num_envs:
                raise ValueError(f"{len(seed)} seeds for {self.num_envs} envs")
            seeds = list(seed)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        idx = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        obs, env_infos = self.core.reset_envs(idx, [seeds[i] for i in idx], options or None)
        self._obs[idx] = obs
        self._autoreset[idx] = False
        infos: dict = {}
        for i, info in zip(idx.tolist(), env_infos):
            infos = self._add_info(infos, info, i)
        return self._obs.copy(), infos

    def step(self, actions):
        was = self._autoreset
        obs, rew, term, trunc, raw = self.core.step(actions, skip=was if was.any() else None)
        if was.any():
            idx = np.flatnonzero(was)
            obs[idx] = self.core.reset_envs(idx, [None] * len(idx), None)[0]
            rew = np.where(was, 0.0, rew)
            term = term & ~was
            trunc = trunc & ~was
        infos = self.core.batch_info(raw)
        valid = ~was if was.any() else self._ones  # envs reset this step carry no step info
        for k in list(infos):
            infos["_" + k] = valid
        done = term | trunc
        if done.any():
            m = self.core.episode_metrics()
            infos["metrics"] = {k: np.where(done, v, np.nan) for k, v in m.items()}
            infos["_metrics"] = done
        self._autoreset = done
        self._obs = obs
        return obs, rew, term, trunc, infos
