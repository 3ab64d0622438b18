"""PPO-Lagrangian on SB3's PPO: a Lagrange multiplier on the episode safety cost, with SB3 untouched.

Constrained RL (Altman 1999; PPO-Lagrangian as in Ray, Achiam & Amodei, "Benchmarking safe exploration in
deep reinforcement learning", 2019, and OmniSafe's ``common/lagrange.py``): maximise the return subject to
E[sum_t c_t] <= d, with the cost c_t = ``info["cost"]`` and the budget d per episode. The Lagrangian
relaxation trains on the reward

    r'_t = (r_t - lambda c_t) / (1 + lambda)                         (the 1 / (1 + lambda) keeps its scale)

and after every rollout moves the multiplier by projected gradient ascent on the mean episode cost of the
episodes that ended in that rollout:

    lambda <- max(0, lambda + lr_lambda (J_c - d)).

``LagrangianReward`` (a VecEnv wrapper under ``VecNormalize``) applies r'; ``LagrangianCallback`` updates
lambda and logs ``lagrangian/lambda``, ``lagrangian/episode_cost`` and the budget to TensorBoard and to
``lagrangian.csv`` in the run folder. Enabled by a ``lagrangian: {budget, lr, init}`` entry in the agent
config (``configs/agents/ppo_lagrangian.yaml``).

Why not a library: OmniSafe and safety-gymnasium bring their own env API (6-tuple steps, their own
vectorisation) and torch versions; the method is these ten lines on top of SB3, which keeps the batched
plant, VecNormalize, checkpoints and the evaluators identical to the unconstrained recipes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnvWrapper

from magnav_gym.params import UserInputError


@dataclass(frozen=True)
class LagrangianParams:
    budget: float = 1.0  # d: episode cost budget (sum of info["cost"])
    lr: float = 0.05  # lr_lambda per unit of (J_c - d)
    init: float = 0.0  # initial lambda

    def validate(self) -> None:
        for k in ("budget", "lr", "init"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v >= 0):
                raise UserInputError(f"lagrangian.{k} = {v}: must be a finite number >= 0")


class LagrangianReward(VecEnvWrapper):
    """r' = (r - lambda c) / (1 + lambda) with c = info["cost"]; records the cost of finished episodes."""

    def __init__(self, venv, params: LagrangianParams):
        super().__init__(venv)
        params.validate()
        self.params = params
        self.lam = float(params.init)
        self._ep_cost = np.zeros(self.num_envs)
        self.finished_costs: list[float] = []

    def reset(self):
        self._ep_cost[:] = 0.0
        return self.venv.reset()

    def step_wait(self):
        obs, rew, done, infos = self.venv.step_wait()
        cost = np.array([float(i.get("cost", 0.0)) for i in infos])
        self._ep_cost += cost
        for i in np.flatnonzero(done):
            self.finished_costs.append(float(self._ep_cost[i]))
            infos[i]["episode_cost"] = float(self._ep_cost[i])
            self._ep_cost[i] = 0.0
        shaped = (rew - self.lam * cost) / (1.0 + self.lam)
        return obs, shaped.astype(np.float32), done, infos

    def update(self) -> float | None:
        """One multiplier step from the episodes finished since the last update; their mean cost."""
        if not self.finished_costs:
            return None
        jc = float(np.mean(self.finished_costs))
        self.finished_costs = []
        self.lam = max(0.0, self.lam + self.params.lr * (jc - self.params.budget))
        return jc


def find_lagrangian(env) -> LagrangianReward | None:
    e = env
    while e is not None:
        if isinstance(e, LagrangianReward):
            return e
        e = getattr(e, "venv", None)
    return None


CSV_HEAD = "step,lambda,episode_cost,budget"


def last_lambda(outdir: Path) -> float | None:
    """The multiplier at the end of an earlier run in ``outdir`` (to resume), if any."""
    f = Path(outdir) / "lagrangian.csv"
    if not f.is_file():
        return None
    rows = f.read_text().splitlines()[1:]
    return float(rows[-1].split(",")[1]) if rows else None


class LagrangianCallback(BaseCallback):
    def __init__(self, outdir: Path):
        super().__init__()
        self.csv = Path(outdir) / "lagrangian.csv"
        self._rows = self.csv.read_text().splitlines()[1:] if self.csv.is_file() else []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        from magnav_gym.fileio import atomic_write_text

        lag = find_lagrangian(self.model.get_env())
        if lag is None:
            return
        jc = lag.update()
        self.logger.record("lagrangian/lambda", lag.lam)
        self.logger.record("lagrangian/budget", lag.params.budget)
        if jc is not None:
            self.logger.record("lagrangian/episode_cost", jc)
        self._rows.append(f"{self.num_timesteps},{lag.lam!r},{jc if jc is not None else float('nan')!r},"
                          f"{lag.params.budget!r}")
        atomic_write_text(self.csv, CSV_HEAD + "\n" + "\n".join(self._rows) + "\n")
