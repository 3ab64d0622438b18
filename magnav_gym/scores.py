"""Reference scores of the registered tasks and D4RL-style normalised scores.

For every registered id, the mean episode return of a uniform-random policy (score 0) and of the paper's
mode 3 (score 100) under the task's own reward, measured on 100 episodes (trial seeds of
``SeedSequence(2026)``, which neither training nor the benchmark uses) by
``python -m magnav_gym.scores --write``, stored in ``configs/reference_scores.json``:

    normalized_score(env_id, R) = 100 (R - R_random) / (R_mode3 - R_random)

so a controller scoring above 100 earns more reward than mode 3 on that task. (Returns are negative: the
reward terms are penalties; a random policy loses the MO within seconds and pays the ``lost`` term only if
the task's reward charges it, which the registered tasks do not.)
"""

from __future__ import annotations

import json
import sys

import numpy as np

from .params import UserInputError

SEED = 2026
EPISODES = 100
FILE = "reference_scores.json"


def reference_scores() -> dict[str, dict[str, float]]:
    """{env_id: {"random": mean return, "mode3": mean return, "episodes": n}} from the shipped file."""
    from .config import config_root

    return json.loads((config_root() / FILE).read_text())


def normalized_score(env_id: str, episode_return) -> np.ndarray | float:
    ref = reference_scores()
    if env_id not in ref:
        raise UserInputError(f"no reference scores for {env_id!r}; tasks: {sorted(ref)}")
    lo, hi = ref[env_id]["random"], ref[env_id]["mode3"]
    out = 100.0 * (np.asarray(episode_return, dtype=float) - lo) / (hi - lo)
    return float(out) if out.ndim == 0 else out


def episode_returns(env_id: str, policy: str, episodes: int = EPISODES, seed: int = SEED) -> np.ndarray:
    """Returns of ``episodes`` episodes of a policy ('random' or a scripted mode) on a registered task."""
    import gymnasium as gym

    from .controllers import RandomPolicy, make_policy
    from .envs.vector_env import MagNavVectorEnv
    from .experiments.rollout import trial_seeds

    spec = gym.spec(env_id)
    venv = MagNavVectorEnv(episodes, **spec.kwargs, max_episode_steps=spec.max_episode_steps)
    pol = RandomPolicy(venv.config, seed=seed) if policy == "random" else make_policy(policy, venv.config)
    obs, _ = venv.reset(seed=trial_seeds(seed, episodes), options=pol.reset_options())
    ret = np.zeros(episodes)
    done = np.zeros(episodes, dtype=bool)
    state, start = None, np.ones(episodes, dtype=bool)
    while not done.all():
        a, state = pol.predict(obs, state, start)
        start[:] = False
        obs, r, term, trunc, _ = venv.step(a)
        ret += np.where(done, 0.0, r)
        done |= term | trunc
    return ret


def measure(episodes: int = EPISODES) -> dict[str, dict[str, float]]:
    from .registration import TASKS

    return {env_id: {"random": float(episode_returns(env_id, "random", episodes).mean()),
                     "mode3": float(episode_returns(env_id, "mode3", episodes).mean()), "episodes": episodes}
            for env_id in TASKS}


if __name__ == "__main__":
    data = measure()
    text = json.dumps(data, indent=2) + "\n"
    if "--write" in sys.argv:
        from .config import config_root
        from .fileio import atomic_write_text

        atomic_write_text(config_root() / FILE, text)
    print(text)
