"""Stable-Baselines3 ``VecEnv`` over the batched core: SB3 trains on N plants stepped by one kernel call.

SB3 semantics: done envs are reset within the same ``step_wait``; the final observation is in
``infos[i]["terminal_observation"]``; ``infos[i]["TimeLimit.truncated"]`` marks truncation; at an episode
end ``infos[i]["episode"] = {"r", "l", "t"}`` (as ``Monitor`` writes it) and ``infos[i]["metrics"]``.
Requires the ``rl`` extra.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from ..config import EnvConfig, make_config
from .core import MagNavCore


class MagNavSB3VecEnv(VecEnv):
    def __init__(self, num_envs: int, config: EnvConfig | dict | str | None = None, *,
                 profile: str | None = None, scenario: str | None = None,
                 overrides: dict[str, Any] | None = None, seed: int | None = None):
        self.config = make_config(config, profile_name=profile, scenario_name=scenario, overrides=overrides)
        self.core = MagNavCore(self.config, num_envs)
        self.render_mode = None
        super().__init__(num_envs, self.core.observation_space, self.core.action_space)
        self._seed = seed
        self._actions = np.zeros((num_envs, 2))
        self._ep_return = np.zeros(num_envs)
        self._ep_len = np.zeros(num_envs, dtype=np.int64)
        self._t0 = time.time()

    def seed(self, seed: int | None = None):
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def reset(self):
        seeds = self.seed(self._seed) if self._seed is not None else [None] * self.num_envs
        obs, _ = self.core.reset_envs(np.arange(self.num_envs), seeds, None)
        self._seed = None  # later resets continue the streams, like SB3's own VecEnvs
        self._ep_return[:] = 0.0
        self._ep_len[:] = 0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rew, term, trunc, raw = self.core.step(self._actions)
        self._ep_return += rew
        self._ep_len += 1
        done = term | trunc
        infos = [self.core.row_info(raw, i) for i in range(self.num_envs)]
        if done.any():
            metrics = self.core.episode_metrics()
            idx = np.flatnonzero(done)
            for i in idx:
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                infos[i]["episode"] = {"r": float(self._ep_return[i]), "l": int(self._ep_len[i]),
                                       "t": round(time.time() - self._t0, 6)}
                infos[i]["metrics"] = {k: float(v[i]) for k, v in metrics.items()}
            obs[idx] = self.core.reset_envs(idx, [None] * len(idx), None)[0]
            self._ep_return[idx] = 0.0
            self._ep_len[idx] = 0
        return obs, rew.astype(np.float32), done, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None):
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._get_indices(indices)]

    def get_images(self):
        return [None for _ in range(self.num_envs)]
