"""Gymnasium registration of the MagNav environments (string entry points, so importing is cheap)."""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "MagNav-v0"
MAX_EPISODE_STEPS = 360  # 12 s at the default 30 Hz camera rate; the env also truncates at its own horizon


def register_envs() -> None:
    if ENV_ID in gym.registry:
        return
    gym.register(
        id=ENV_ID,
        entry_point="magnav_gym.envs.magnav_env:MagNavEnv",
        vector_entry_point="magnav_gym.envs.vector_env:MagNavVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
