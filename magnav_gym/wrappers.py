"""Wrappers for code that expects other conventions than Gymnasium's 5-tuple with the cost in ``info``.

* ``CostStepWrapper`` -- safety-gymnasium's step: ``(obs, reward, cost, terminated, truncated, info)``, with
  ``cost = info["cost"]`` (the mean excess of the normal force over the task's limit during the step, in
  units of N_s, see ``MagNavEnv``). The episode cost budget of a task is ``env.unwrapped.cost_budget``
  (``registration.COST_BUDGETS``; None for tasks without one).
"""

from __future__ import annotations

import gymnasium as gym


class CostStepWrapper(gym.Wrapper):
    """``step`` returns ``(obs, reward, cost, terminated, truncated, info)`` (safety-gymnasium order)."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, info["cost"], terminated, truncated, info

