"""Score a policy with plain Stable-Baselines3 (``evaluate_policy``) on the batched env, set up as the
project's own evaluation sets it up.

A learned policy only scores right in the env it was trained in (its ``env.yaml``: observation layout, action
mapping, start tilt, reward) and on observations normalised with its saved statistics; a scripted mode needs
its start pose at *every* reset (``reset_options()``: SB3's ``set_options`` only reaches the next reset, and
``evaluate_policy`` runs several episodes per env). ``scoring_setup`` does both::

    from stable_baselines3.common.evaluation import evaluate_policy
    from magnav_agents.scoring import scoring_setup

    policy, venv = scoring_setup("ppo", n_envs=8, seed=7)      # a shipped name, a run folder or a model.zip
    mean, std = evaluate_policy(policy, venv, n_eval_episodes=16)
    policy, venv = scoring_setup("mode3", n_envs=8, seed=7)    # a scripted mode, in MagNav-v0
    mean3, std3 = evaluate_policy(policy, venv, n_eval_episodes=16)

Returns are those of each policy's own env (the learned policies' training env weighs the load more than
MagNav-v0): compare policies on the task metrics (``infos[i]["metrics"]``, ``episode_metrics`` below), as
``magnav benchmark`` does. The first episode of env i is trial ``experiments.rollout.trial_seeds(seed,
n_envs)[i]`` of ``magnav evaluate`` / ``rollout`` (tested equal); later episodes continue each env's streams.
"""

from __future__ import annotations

from pathlib import Path

from magnav_gym.params import UserInputError


def model_path(policy: str | Path) -> Path:
    """The ``model.zip`` of a shipped policy's name (``magnav_gym.experiments.evaluate.shipped_policies``), of a
    run folder, or the zip itself."""
    from magnav_gym.experiments.evaluate import shipped_policies

    shipped = shipped_policies()
    path = shipped.get(str(policy), Path(policy))
    if path.is_dir() and (path / "model.zip").is_file():
        path = path / "model.zip"
    if path.suffix != ".zip" or not path.is_file():
        raise UserInputError(f"policy {str(policy)!r}: not a shipped policy ({sorted(shipped)}), a run folder with a "
                             "model.zip, or a Stable-Baselines3 .zip")
    return path


def scoring_setup(policy: str | Path, n_envs: int = 8, *, seed: int = 0, overrides: dict | None = None,
                  allow_pickle: bool = False):
    """``(predictor, venv)`` for ``evaluate_policy(predictor, venv, ...)``.

    * A learned policy (shipped name, run folder, ``.zip``): ``venv`` is ``MagNavSB3VecEnv`` in the env the
      policy was trained in (the record beside the model) with ``overrides`` on top, under a frozen
      ``VecNormalize`` holding the JSON statistics saved beside the model (raw rewards); ``predictor`` is the
      network rebuilt from the zip without unpickling (``factory.load_agent``; with ``allow_pickle``, SB3's
      own ``load``). ``PPO.load(model_path(name))`` on the same ``venv`` gives the same actions.
    * A scripted mode (``magnav_gym.controllers.POLICIES``): ``venv`` is ``MagNavSB3VecEnv`` of MagNav-v0 with
      ``overrides``, whose every reset (autoresets included) takes the mode's ``reset_options()``.

    Env i's first episode is trial ``trial_seeds(seed, n_envs)[i]``."""
    from magnav_gym.config import make_config
    from magnav_gym.controllers import POLICIES, make_policy
    from magnav_gym.envs.sb3 import MagNavSB3VecEnv
    from magnav_gym.experiments.rollout import trial_seeds

    seeds = trial_seeds(seed, n_envs)
    if str(policy) in POLICIES:
        cfg = make_config(overrides=overrides)
        ctl = make_policy(str(policy), cfg)
        return ctl, MagNavSB3VecEnv(n_envs, cfg, seed=seeds, reset_options=ctl.reset_options())
    from magnav_gym.config import to_dict

    from .factory import load_agent, trained_interface

    path = model_path(policy)
    cfg = trained_interface(path)
    if overrides:
        cfg = make_config(to_dict(cfg), overrides=overrides)
    agent = load_agent(path, cfg, allow_pickle=allow_pickle)  # checks the interface and the statistics
    venv = MagNavSB3VecEnv(n_envs, cfg, seed=seeds)
    if agent.obs_rms is None:
        return agent.model, venv
    from stable_baselines3.common.vec_env import VecNormalize

    vn = VecNormalize(venv, training=False, norm_obs=True, norm_reward=False, clip_obs=agent.clip_obs,
                      epsilon=agent.epsilon)
    vn.obs_rms.mean, vn.obs_rms.var = agent.obs_rms.mean.copy(), agent.obs_rms.var.copy()  # validated by load_agent
    return agent.model, vn


def episode_metrics(store: list):
    """An ``evaluate_policy`` callback that appends each finished episode's ``metrics`` dict to ``store``::

        found = []
        evaluate_policy(policy, venv, n_eval_episodes=16, callback=episode_metrics(found))
        er_mm = 1e3 * np.mean([m["Er"] for m in found])
    """
    def callback(local_vars: dict, _globals: dict) -> None:
        if local_vars.get("done") and "metrics" in local_vars.get("info", {}):
            store.append(local_vars["info"]["metrics"])

    return callback
