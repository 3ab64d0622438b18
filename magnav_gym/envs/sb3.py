"""Stable-Baselines3 ``VecEnv`` over the batched core: SB3 trains on N plants stepped by one kernel call.

SB3 semantics, as ``DummyVecEnv``: done envs are reset within the same ``step_wait``; the final observation
is in ``infos[i]["terminal_observation"]``; ``infos[i]["TimeLimit.truncated"]`` marks truncation; ``seed``
and ``set_options`` apply to the next ``reset()``. At an episode end ``infos[i]["episode"] = {"r", "l", "t"}``
as SB3's ``Monitor`` writes it (raw, unnormalised return), so ``env_is_wrapped(Monitor)`` is true and
``evaluate_policy`` / ``EvalCallback`` report raw returns even under ``VecNormalize``; ``infos[i]["metrics"]``
holds the task metrics. Requires the ``rl`` extra.

``MagNavSB3VecEnv(n, env_id="MagNav-LowLoad-v0")`` builds a registered task (its config, with ``overrides``
etc. on top) and carries its ``spec`` and ``cost_budget``. ``get_attr`` / ``env_method`` give one value per
env: per-env ``params``, ``perturbation`` and ``reference``; the shared value of everything else (``spec``,
``clocks``, ``cost_budget``, ``layout``, ``config``, ...). ``render_mode="rgb_array"`` draws every env's frame
(``get_images``; ``render()`` tiles them, so that SB3's ``VecVideoRecorder`` records the batch): keep N small
for videos. ``reset_options`` apply to every reset, autoresets included (e.g. a scripted mode's
``reset_options()``: its start pose); ``seed`` is one int (env i gets seed + i) or one seed per env.
Scoring a shipped or trained policy with ``evaluate_policy``: ``magnav_agents.scoring.scoring_setup``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from ..config import EnvConfig, make_config
from ..params import UserInputError
from .core import MagNavCore
from .vector_env import PER_ENV_ATTRS, clocks, cost_budget


def _registered(env_id: str, config, profile, scenario, overrides):
    """The spec of a registered MagNav task and the make_config arguments it stands for (the caller's on top)."""
    import copy

    import gymnasium as gym

    try:
        spec = copy.deepcopy(gym.spec(env_id))
    except gym.error.Error as e:
        raise UserInputError(f"env_id {env_id!r}: not a registered env ({e}); use one of the MagNav ids, e.g. "
                             "'MagNav-v0' (magnav_gym.registration.TASKS)") from None
    unknown = set(spec.kwargs) - {"config", "profile", "scenario", "overrides"}
    if unknown or not str(spec.entry_point).startswith("magnav_gym.envs.magnav_env"):
        raise UserInputError(f"env_id {env_id!r} is not a MagNav-v0-family task (entry point {spec.entry_point}); "
                             "MagNavSB3VecEnv builds those only")
    if config is not None:
        raise UserInputError(f"pass env_id ({env_id!r}) or config, not both: the task's config is "
                             f"{spec.kwargs.get('config')!r}; change it with overrides=")
    mine = {"profile": profile, "scenario": scenario, "overrides": overrides}
    spec.kwargs = {**spec.kwargs, **{k: v for k, v in mine.items() if v is not None}}
    kw = spec.kwargs
    return spec, (kw.get("config"), kw.get("profile"), kw.get("scenario"), kw.get("overrides"))


class MagNavSB3VecEnv(VecEnv):
    def __init__(self, num_envs: int, config: EnvConfig | dict | str | None = None, *,
                 profile: str | None = None, scenario: str | None = None,
                 overrides: dict[str, Any] | None = None, seed: int | list[int] | None = None,
                 env_id: str | None = None, render_mode: str | None = None, reset_options: dict | None = None):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or not 1 <= num_envs <= 1_000_000:
            raise UserInputError(f"num_envs = {num_envs!r}: an integer in 1..1000000")
        if render_mode not in (None, "rgb_array"):
            raise UserInputError(f"render_mode {render_mode!r} is not supported; use 'rgb_array' or None")
        self.spec = None  # as an env built without gym.make
        if env_id is not None:
            self.spec, (config, profile, scenario, overrides) = _registered(env_id, config, profile, scenario,
                                                                            overrides)
        self.config = make_config(config, profile_name=profile, scenario_name=scenario, overrides=overrides)
        self.core = MagNavCore(self.config, int(num_envs))
        self.render_mode = render_mode
        super().__init__(int(num_envs), self.core.observation_space, self.core.action_space)
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": round(self.config.plant.sensor.camera_rate)}
        if isinstance(seed, (list, tuple, np.ndarray)):  # one seed per env (e.g. experiments.rollout.trial_seeds)
            if len(seed) != self.num_envs:
                raise UserInputError(f"{len(seed)} seeds for {self.num_envs} envs")
            self._seeds = [int(s) for s in seed]
        elif seed is not None:
            self.seed(seed)
        # options of every reset, autoresets included (set_options adds to them for the next reset only)
        if reset_options is not None and not isinstance(reset_options, dict):
            raise UserInputError(f"reset_options = {reset_options!r}: a dict of reset options, e.g. {{'theta0': 1.4}}")
        self.episode_options = dict(reset_options or {})
        self._actions = np.zeros((self.num_envs, 2))
        self._ep_return = np.zeros(self.num_envs)
        self._ep_len = np.zeros(self.num_envs, dtype=np.int64)
        self._t0 = time.time()
        self._started = False

    def reset(self):
        opts = [{**self.episode_options, **o} for o in self._options]
        groups: dict[str, list[int]] = {}
        for i, o in enumerate(opts):  # envs with the same options reset in one batched call
            groups.setdefault(repr(sorted(o.items())), []).append(i)
        obs = np.empty((self.num_envs,) + self.observation_space.shape, dtype=np.float32)
        for members in groups.values():
            idx = np.array(members)
            o = opts[members[0]]
            ob, infos = self.core.reset_envs(idx, [self._seeds[i] for i in members], o or None)
            obs[idx] = ob
            for i, info in zip(members, infos):
                self.reset_infos[i] = info
        self._reset_seeds()  # later resets continue each env's streams, as SB3's own VecEnvs
        self._reset_options()
        self._ep_return[:] = 0.0
        self._ep_len[:] = 0
        self._started = True
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        if not self._started:
            raise RuntimeError("call reset() before step()")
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
                infos[i]["metrics"] = {k: v[i] for k, v in metrics.items()}
            obs[idx] = self.core.reset_envs(idx, [None] * len(idx), self.episode_options or None)[0]
            self._ep_return[idx] = 0.0
            self._ep_len[idx] = 0
        return obs, rew.astype(np.float32), done, infos

    def close(self) -> None:
        pass

    # --------------------------------------------------------------------------- attribute access
    @property
    def clocks(self) -> dict[str, float]:
        """As ``MagNavEnv.clocks`` (shared by the envs)."""
        return clocks(self.core)

    @property
    def cost_budget(self) -> float | None:
        """The registered task's episode cost budget (``env_id=``), else None."""
        return cost_budget(self.spec)

    def _value(self, name: str):
        for obj in (self, self.core):
            if hasattr(obj, name):
                return getattr(obj, name)
        raise AttributeError(f"MagNavSB3VecEnv has no attribute {name!r}")

    def get_attr(self, attr_name: str, indices=None):
        idx = list(self._get_indices(indices))
        if attr_name in PER_ENV_ATTRS:
            values = getattr(self.core, attr_name)
            return [values[i] for i in idx]
        v = self._value(attr_name)
        return [v for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        if attr_name in PER_ENV_ATTRS or attr_name in ("config", "core", "num_envs"):
            raise AttributeError(f"set_attr({attr_name!r}): set it through the config when building the env")
        if indices is not None and len(list(self._get_indices(indices))) != self.num_envs:
            raise UserInputError("set_attr: the sub-envs share one batched core; set an attribute for all of them")
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        idx = list(self._get_indices(indices))
        if method_name in PER_ENV_ATTRS:
            return self.get_attr(method_name, indices)
        fn = self._value(method_name)
        out = fn(*method_args, **method_kwargs) if callable(fn) else fn  # shared: computed once
        return [out for _ in idx]

    def env_is_wrapped(self, wrapper_class, indices=None):
        # the episode statistics are written exactly as Monitor writes them (see the module docstring)
        return [wrapper_class is Monitor for _ in self._get_indices(indices)]

    def get_images(self):
        """Every env's current frame (``MagNavEnv.render``'s drawing) with ``render_mode="rgb_array"``."""
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        from ..physics import plant as P
        from .render import render_frame

        c = self.core
        frames = []
        for i in range(self.num_envs):
            p, s, d = c.params[i], c.state[i], c.diag[i]
            frames.append(render_frame(x=s[P.S_X], x_m=s[P.S_X_M], theta_m=s[P.S_THETA_M], x_ref=d[P.D_X_REF],
                                       normal_force=d[P.D_N], force_x=d[P.D_F_MX], force_z=d[P.D_F_MZ],
                                       n_limit=c.n_limit, force_scale=1e-6 * c.force_scale, radius=p.mo.radius,
                                       magnet_side=p.magnet.side_z, depth=p.magnet.depth,
                                       regime=int(d[P.D_REGIME]), t=s[P.S_T]))
        return frames
