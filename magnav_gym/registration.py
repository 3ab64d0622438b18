"""Gymnasium registration of the MagNav tasks (string entry points, so importing is cheap: no numba).

Every task is ``MagNavEnv`` with the env config in ``configs/tasks/`` named below; its
``max_episode_steps`` is the config's horizon at the 30 Hz camera rate (a test checks each against its
config). Tasks, with their settings, are documented in ``MagNavEnv``'s docstring and the README.

The ids are registered by ``import magnav_gym`` and, in every Python process of an environment where
magnav-gym is pip-installed, as soon as gymnasium is imported (``_magnav_gym_hook.py``), so that the
plain ids also work in spawned worker processes.
"""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "MagNav-v0"
MAX_EPISODE_STEPS = 360  # 12 s at the default 30 Hz camera rate

# id -> (task config in configs/tasks/, or None for MagNav-v0's defaults; max_episode_steps)
TASKS: dict[str, tuple[str | None, int]] = {
    "MagNav-v0": (None, 360),  # the paper's Monte Carlo setting (= configs/tasks/monte_carlo.yaml)
    "MagNav-Table4-v0": ("configs/tasks/table4.yaml", 360),
    "MagNav-Bench-v0": ("configs/tasks/bench.yaml", 609),
    "MagNav-Random-v0": ("configs/tasks/random.yaml", 360),
    "MagNav-Robust-v0": ("configs/tasks/robustness.yaml", 360),
    "MagNav-ProfileR-v0": ("configs/tasks/profile_r.yaml", 360),
    "MagNav-LowLoad-v0": ("configs/tasks/low_load.yaml", 360),
}

# Safe-RL convention: the episode cost budget (sum of info["cost"] over an episode) of constrained tasks.
# info["cost"] per step = (1/T_c) int max(0, N - N_limit) dt / N_s: the mean excess over the step in units of
# N_s (1 uN in Profile P). A budget of 1 allows, e.g., 0.1 uN of excess during 10 frames. Measured on
# MagNav-LowLoad-v0 (100 episodes): mode 1 369, mode 2 260, uniform random actions 429, mode 3 0.13.
COST_BUDGETS: dict[str, float] = {"MagNav-LowLoad-v0": 1.0}

# MagNav-Lumen (issue 23): MagNavLumenEnv with the config in configs/lumen_tasks/; max_episode_steps = the
# config's task.horizon (24 s) at 30 Hz (tests/test_lumen_env.py checks each against its config)
LUMEN_TASKS: dict[str, tuple[str, int]] = {
    "MagNav-Lumen-v0": ("configs/lumen_tasks/smooth.yaml", 720),
    "MagNav-Lumen-Arc-v0": ("configs/lumen_tasks/arc.yaml", 720),
    "MagNav-Lumen-SBend-v0": ("configs/lumen_tasks/sbend.yaml", 720),
    "MagNav-Lumen-Branch-v0": ("configs/lumen_tasks/branch.yaml", 720),
    "MagNav-Lumen-Straight-v0": ("configs/lumen_tasks/straight.yaml", 720),
}


def register_envs() -> None:
    for env_id, (config, steps) in TASKS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="magnav_gym.envs.magnav_env:MagNavEnv",
            vector_entry_point="magnav_gym.envs.vector_env:MagNavVectorEnv",
            max_episode_steps=steps,
            kwargs={} if config is None else {"config": config},
        )
    for env_id, (config, steps) in LUMEN_TASKS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="magnav_gym.envs.lumen_env:MagNavLumenEnv",
                         vector_entry_point="magnav_gym.envs.lumen_vector_env:MagNavLumenVectorEnv",
                         max_episode_steps=steps, kwargs={"config": config})
