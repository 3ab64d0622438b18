"""Native vector env over the same plant step: ``gym.make_vec("MagNav-v0", num_envs=N,
vectorization_mode="vector_entry_point")``.

Seeding follows Gymnasium's convention: ``reset(seed=s)`` seeds sub-env i with s + i, so the batch equals N
single envs reset with seeds s, s+1, ... (tested step by step, in every autoreset mode).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..config import EnvConfig, make_config
from ..params import UserInputError
from .core import MagNavCore

PER_ENV_ATTRS = ("params", "perturbation", "reference")  # one value per sub-env (rows of the core)
# arguments of gym.make_vec / the vector entry point that a sub-env's spec (what gym.make builds) does not have
_VECTOR_KWARGS = ("num_envs", "vectorization_mode", "vector_kwargs", "wrappers", "max_episode_steps",
                  "autoreset_mode")


def sub_env_spec(spec):
    """The spec of one sub-env, as ``SyncVectorEnv.get_attr("spec")`` gives it: the vector spec without the
    vector arguments (``None`` for an env built without ``gym.make_vec``, as ``MagNavEnv(...)``)."""
    if spec is None:
        return None
    import copy

    out = copy.deepcopy(spec)
    out.kwargs = {k: v for k, v in spec.kwargs.items() if k not in _VECTOR_KWARGS}
    return out


def clocks(core: MagNavCore) -> dict[str, float]:
    """``MagNavEnv.clocks`` of a core: control and camera period, physics substep (s), substeps per step,
    horizon (s)."""
    return {"control_period": core.period, "camera_period": core.period, "substep": core.substep,
            "substeps": core.substeps, "horizon": core.config.scenario.horizon}


def cost_budget(spec) -> float | None:
    """The episode cost budget of a registered task (``registration.COST_BUDGETS``), if it has one."""
    from ..registration import COST_BUDGETS

    return COST_BUDGETS.get(getattr(spec, "id", None)) if spec is not None else None


def reset_request(num_envs: int, seed, options: dict | None) -> tuple[list, np.ndarray, dict]:
    """A vector env's ``reset(seed, options)`` read as Gymnasium's vector envs read it: (one seed per env,
    ``seed + i`` for an int or the list given; the envs to reset, ``options["reset_mask"]`` or all; the
    other options)."""
    if seed is None or isinstance(seed, int):
        seeds = [None if seed is None else seed + i for i in range(num_envs)]
    else:
        if len(seed) != num_envs:
            raise UserInputError(f"{len(seed)} seeds for {num_envs} envs")
        seeds = list(seed)
    options = dict(options or {})
    mask = options.pop("reset_mask", None)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool).reshape(-1)
        if mask.shape != (num_envs,):
            raise UserInputError(f"options['reset_mask'] has shape {mask.shape}, expected ({num_envs},)")
    return seeds, (np.arange(num_envs) if mask is None else np.flatnonzero(mask)), options


class MagNavVectorEnv(VectorEnv):
    """N MagNav envs stepped by one call of the batched plant kernel.

    Arguments are those of ``MagNavEnv`` plus ``num_envs``, ``max_episode_steps`` (``gym.make_vec`` passes
    the registered one) and ``autoreset_mode`` (Gymnasium's ``AutoresetMode``):

    * ``NEXT_STEP`` (default): an env that ended is reset by the following ``step``, which returns its
      reset observation with reward 0 and no termination;
    * ``SAME_STEP``: it is reset in the step that ended it; the step returns the reset observation and puts
      the last one in ``info["final_obs"]`` and that step's info in ``info["final_info"]`` (masked);
    * ``DISABLED``: the caller resets ended envs with ``reset(options={"reset_mask": mask})``; stepping an
      ended env raises.

    ``info`` holds the per-step entries of ``MagNavEnv`` as arrays of shape (N,) (with Gymnasium's ``_key``
    masks); ``info["metrics"]`` holds ``metrics.KEYS`` arrays for the envs whose episode ended this step
    (mask ``_metrics``). ``reset`` returns ``info["state"]``; the sampled parameters and references are
    ``get_attr("perturbation")`` and ``get_attr("reference")``. ``get_attr`` / ``set_attr`` / ``call`` follow
    ``SyncVectorEnv``: a tuple of one value per sub-env (per-env ``params``, ``perturbation`` and ``reference``;
    the shared value for everything else, e.g. ``clocks``, ``cost_budget``, ``layout``, ``config``);
    ``get_attr("spec")`` is a sub-env's spec (``gym.make``'s, without the vector arguments), ``.spec`` the
    vector env's own.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, config: EnvConfig | dict | str | None = None, *,
                 profile: str | None = None, scenario: str | None = None,
                 overrides: dict[str, Any] | None = None, render_mode: str | None = None,
                 max_episode_steps: int | None = None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP):
        if render_mode is not None:
            raise UserInputError("the vector env does not render; use gym.make('MagNav-v0', render_mode=...)")
        self.config = make_config(config, profile_name=profile, scenario_name=scenario, overrides=overrides)
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or not 1 <= num_envs <= 1_000_000:
            raise UserInputError(f"num_envs = {num_envs!r}: an integer in 1..1000000")
        self.num_envs = int(num_envs)
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise UserInputError(f"autoreset_mode = {autoreset_mode!r}: one of "
                             f"{[m.value for m in AutoresetMode]}") from None
        self.metadata = dict(self.metadata, autoreset_mode=self.autoreset_mode)
        self.core = MagNavCore(self.config, self.num_envs)
        if max_episode_steps is not None:  # gym.make_vec passes the registered limit
            from .magnav_env import warn_if_cut

            warn_if_cut(self.core, int(max_episode_steps))
            self.core.max_frames = min(self.core.max_frames, int(max_episode_steps))
        self.single_observation_space = self.core.observation_space
        self.single_action_space = self.core.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.layout = self.core.layout
        self.obs_index = self.layout.index
        self.render_mode = None
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._needs_reset = np.ones(self.num_envs, dtype=bool)  # until the first reset, and after a failure
        self._obs = np.zeros((self.num_envs, len(self.layout)), dtype=np.float32)
        self._ones = np.ones(self.num_envs, dtype=bool)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        super().reset(seed=seed if seed is None or isinstance(seed, int) else None)
        seeds, idx, options = reset_request(self.num_envs, seed, options)
        self._needs_reset[idx] = True  # stays so if the reset fails
        obs, env_infos = self.core.reset_envs(idx, [seeds[i] for i in idx], options or None)
        self._obs[idx] = obs
        self._autoreset[idx] = False
        self._needs_reset[idx] = False
        infos: dict = {}
        for i, info in zip(idx.tolist(), env_infos):
            # only keys the step info has too (torchrl's readers expect that); the sampled parameters and
            # references are per-env attributes: get_attr("perturbation"), get_attr("reference")
            infos = self._add_info(infos, {"state": info["state"]}, i)
        return self._obs.copy(), infos

    def step(self, actions):
        if self._needs_reset.any():
            bad = np.flatnonzero(self._needs_reset)
            raise RuntimeError(f"sub-env(s) {bad.tolist()[:8]} need a reset before step(): call reset() first "
                               "(and after a failed reset)")
        mode = self.autoreset_mode
        was = self._autoreset if mode == AutoresetMode.NEXT_STEP else None
        if mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise RuntimeError(f"autoreset_mode DISABLED: sub-env(s) {np.flatnonzero(self._autoreset).tolist()[:8]} "
                               "ended; reset them with reset(options={'reset_mask': mask}) before stepping")
        skip = was if was is not None and was.any() else None
        obs, rew, term, trunc, raw = self.core.step(actions, skip=skip)
        if skip is not None:
            idx = np.flatnonzero(skip)
            obs[idx] = self.core.reset_envs(idx, [None] * len(idx), None)[0]
            rew = np.where(skip, 0.0, rew)
            term = term & ~skip
            trunc = trunc & ~skip
        infos = self.core.batch_info(raw)
        valid = ~skip if skip is not None else self._ones  # envs reset this step carry no step info
        for k in list(infos):
            infos["_" + k] = valid
        done = term | trunc
        if done.any():
            m = self.core.episode_metrics()
            infos["metrics"] = {k: np.where(done, v, np.nan) for k, v in m.items()}
            infos["_metrics"] = done
            if mode == AutoresetMode.SAME_STEP:
                idx = np.flatnonzero(done)
                final = {k: v for k, v in infos.items() if not k.startswith("_")}
                infos["final_obs"] = np.where(done[:, None], obs, np.nan).astype(obs.dtype)
                infos["_final_obs"] = done
                infos["final_info"] = final
                infos["_final_info"] = done
                obs[idx] = self.core.reset_envs(idx, [None] * len(idx), None)[0]
        self._autoreset = done if mode != AutoresetMode.SAME_STEP else np.zeros(self.num_envs, dtype=bool)
        self._obs = obs
        return obs, rew, term, trunc, infos

    # ------------------------------------------------------------------------------- attributes
    @property
    def clocks(self) -> dict[str, float]:
        """As ``MagNavEnv.clocks`` (shared by the sub-envs)."""
        return clocks(self.core)

    @property
    def cost_budget(self) -> float | None:
        """As ``MagNavEnv.cost_budget``: the registered task's episode cost budget (``gym.make_vec``), else None."""
        return cost_budget(self.spec)

    def _value(self, name: str):
        if name == "spec":  # a sub-env's spec, as SyncVectorEnv gives it (the vector env's own is .spec)
            return sub_env_spec(self.spec)
        for obj in (self, self.core):
            if hasattr(obj, name):
                return getattr(obj, name)
        raise AttributeError(f"the MagNav vector env has no attribute {name!r}")

    def get_attr(self, name: str) -> tuple[Any, ...]:
        if name in PER_ENV_ATTRS:
            return tuple(getattr(self.core, name))
        v = self._value(name)
        return tuple(v for _ in range(self.num_envs))

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        if name in PER_ENV_ATTRS:
            return self.get_attr(name)
        v = self._value(name)
        out = v(*args, **kwargs) if callable(v) else v  # shared by every sub-env: computed once
        return tuple(out for _ in range(self.num_envs))

    def set_attr(self, name: str, values: Any) -> None:
        if name in PER_ENV_ATTRS or name in ("config", "core", "num_envs", "autoreset_mode"):
            raise AttributeError(f"set_attr({name!r}): set it through the config when building the env")
        if isinstance(values, (list, tuple)):
            if len(values) != self.num_envs:
                raise UserInputError(f"set_attr: {len(values)} values for {self.num_envs} envs")
            if any(v is not values[0] and v != values[0] for v in values):
                raise UserInputError(f"set_attr({name!r}): the sub-envs share one value (one batched core)")
            values = values[0]
        setattr(self, name, values)
