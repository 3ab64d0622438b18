"""PPO-Lagrangian on SB3's PPO: a Lagrange multiplier on the episode safety cost, with SB3 untouched.

Constrained RL (Altman 1999; PPO-Lagrangian as in Ray, Achiam & Amodei, "Benchmarking safe exploration in
deep reinforcement learning", 2019, and OmniSafe's ``common/lagrange.py``): maximise the return subject to
E[sum_t c_t] <= d, with the cost c_t = ``info["cost"]`` and the budget d per episode. The Lagrangian
relaxation trains on the reward

    r'_t = (r_t - lambda c_t) / (1 + lambda)                         (the 1 / (1 + lambda) keeps its scale)

and after every rollout moves the multiplier from the mean episode cost J_c of the episodes that ended in
that rollout, as the PID Lagrangian of Stooke, Achiam & Abbeel ("Responsive safety in reinforcement
learning by PID Lagrangian methods", ICML 2020), with the error clipped:

    e = clip(J_c - d, -e_max, e_max)
    I <- max(0, I + lr e)                          (lr = k_I: plain projected dual ascent when k_P = k_D = 0)
    lambda = max(0, I + k_P e + k_D max(0, J_c - J_c,prev))

Why not plain dual ascent (k_P = 0, no clip): an untrained policy's episode cost is in the hundreds
against a budget of 1, so the first few updates drove lambda to ~19 while the cost fell to 0 within
150k steps; lambda then decayed at lr per update and stayed above 18 for the whole run, and the policy
kept N far below the limit (NMax 0.67 uN against 1 uN) at twice mode 3's tracking error. Clipping the
error bounds how fast the integral winds up; the proportional term responds at once to a violation
and releases as soon as it ends.

``LagrangianReward`` (a VecEnv wrapper under ``VecNormalize``) applies r'; ``LagrangianCallback`` updates
lambda and logs ``lagrangian/lambda``, ``lagrangian/episode_cost`` and the budget to TensorBoard and to
``lagrangian.csv`` in the run folder. Enabled by a ``lagrangian: {budget, lr, init, kp, kd, error_clip}``
entry in the agent config (``configs/agents/ppo_lagrangian.yaml``).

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
    lr: float = 0.05  # k_I: integral gain per unit of the (clipped) error J_c - d
    init: float = 0.0  # initial lambda (the integral's start)
    kp: float = 0.0  # k_P: proportional gain
    kd: float = 0.0  # k_D: gain on the rise of J_c since the last update
    error_clip: float = float("inf")  # e_max: |J_c - d| is clipped to this in the I and P terms

    def validate(self) -> None:
        for k in ("budget", "lr", "init", "kp", "kd"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v >= 0):
                raise UserInputError(f"lagrangian.{k} = {v}: must be a finite number >= 0")
        if not self.error_clip > 0:  # inf allowed: no clipping
            raise UserInputError(f"lagrangian.error_clip = {self.error_clip}: must be > 0 (.inf: no clipping)")


class LagrangianReward(VecEnvWrapper):
    """r' = (r - lambda c) / (1 + lambda) with c = info["cost"]; records the cost of finished episodes."""

    def __init__(self, venv, params: LagrangianParams):
        super().__init__(venv)
        params.validate()
        self.params = params
        self.lam = float(params.init)
        self.integral = float(params.init)
        self._last_jc: float | None = None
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
        p = self.params
        jc = float(np.mean(self.finished_costs))
        self.finished_costs = []
        e = float(np.clip(jc - p.budget, -p.error_clip, p.error_clip))
        self.integral = max(0.0, self.integral + p.lr * e)
        rise = max(0.0, jc - self._last_jc) if self._last_jc is not None else 0.0
        self._last_jc = jc
        self.lam = max(0.0, self.integral + p.kp * e + p.kd * rise)
        return jc


def find_lagrangian(env) -> LagrangianReward | None:
    e = env
    while e is not None:
        if isinstance(e, LagrangianReward):
            return e
        e = getattr(e, "venv", None)
    return None


CSV_HEAD = "step,lambda,episode_cost,budget,integral"


def last_state(outdir: Path) -> tuple[float, float] | None:
    """(lambda, integral) at the end of an earlier run in ``outdir`` (to resume), if any."""
    f = Path(outdir) / "lagrangian.csv"
    if not f.is_file():
        return None
    rows = f.read_text().splitlines()[1:]
    if not rows:
        return None
    cols = rows[-1].split(",")
    return float(cols[1]), float(cols[4]) if len(cols) > 4 else float(cols[1])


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
                          f"{lag.params.budget!r},{lag.integral!r}")
        atomic_write_text(self.csv, CSV_HEAD + "\n" + "\n".join(self._rows) + "\n")
