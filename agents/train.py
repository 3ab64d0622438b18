"""Train Stable-Baselines3 PPO or SAC on MagNav-v0: ``magnav train --algo ppo|sac``.

Hyperparameters come from ``configs/agents/<algo>.yaml`` in rl_zoo3's format (keyed by env id), so
``python -m rl_zoo3.train --algo ppo --env MagNav-v0 --gym-packages magnav_gym --conf-file
configs/agents/ppo.yaml`` reads the same file. Training runs on the batched plant (one compiled call
for all envs) under ``VecNormalize``; every checkpoint saves the model and its normalisation statistics;
``--resume`` continues from the last checkpoint with the step counter intact. TensorBoard gets SB3's own
scalars plus the reward terms from ``info`` and the task metrics (Er, ErMax, In, NMax, cost) of periodic
evaluation episodes on fixed seeds.
"""

from __future__ import annotations

import inspect
import json
import re
import time
from pathlib import Path

import numpy as np
import yaml

from magnav_gym.config import ConfigError, _Loader, make_config, write_run_record
from magnav_gym.fileio import atomic_write_text
from magnav_gym.envs.reward import TERMS
from magnav_gym.registration import ENV_ID

from .factory import VECNORM_FILE, NormalizedPolicy, make_vec_env

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs" / "agents"
_INFO_SCALARS = tuple(f"reward/{t}" for t in TERMS) + ("cost",)
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize")


def _algos():
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}


def load_hyperparams(algo: str, path: str | Path | None = None, env_id: str = ENV_ID) -> dict:
    """The ``env_id`` entry of an rl_zoo3-format YAML, checked against the algorithm's arguments."""
    algos = _algos()
    if algo not in algos:
        raise ValueError(f"unknown algorithm {algo!r}: use one of {sorted(algos)}")
    p = Path(path) if path else CONFIG_DIR / f"{algo}.yaml"
    if not p.is_file():
        raise FileNotFoundError(f"hyperparameter file {str(p)!r} not found; pass --config PATH "
                                f"(rl_zoo3 format, keyed by {env_id!r})")
    with open(p, encoding="utf-8") as fh:
        data = yaml.load(fh, Loader=_Loader) or {}  # noqa: S506 - SafeLoader subclass
    if env_id not in data:
        raise ConfigError(f"{p}: no entry for {env_id!r} (found {sorted(data)})")
    hp = dict(data[env_id])
    valid = set(ZOO_KEYS) | set(inspect.signature(algos[algo].__init__).parameters) - {"self", "env"}
    for k in hp:
        if k not in valid:
            raise ConfigError(f"{p}: unknown hyperparameter {k!r} for {algo.upper()}; valid: "
                              f"{', '.join(sorted(valid))}")
    if isinstance(hp.get("policy_kwargs"), str):
        raise ConfigError(f"{p}: policy_kwargs must be a YAML mapping, not a string (nothing is eval'ed)")
    return hp


def _metrics_callback(eval_every: int, n_episodes: int, seed: int, env_cfg):
    from stable_baselines3.common.callbacks import BaseCallback

    from magnav_gym.experiments.rollout import rollout, trial_seeds

    class _TaskMetrics(BaseCallback):
        """Reward terms and cost from ``info`` (means over each rollout) and, every ``eval_every`` steps,
        the task metrics of ``n_episodes`` evaluation episodes on fixed seeds, to TensorBoard."""

        def __init__(self):
            super().__init__()
            self._sums: dict[str, float] = {}
            self._n = 0
            self._next_eval = eval_every
            self._cfg = env_cfg
            self._seeds = trial_seeds(seed, n_episodes)

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", ()):
                for k in _INFO_SCALARS:
                    if k in info:
                        self._sums[k] = self._sums.get(k, 0.0) + float(info[k])
                self._n += 1
            if eval_every and self.num_timesteps >= self._next_eval:
                self._next_eval += eval_every
                self.evaluate()
            return True

        def _on_rollout_end(self) -> None:
            if self._n:
                for k, v in self._sums.items():
                    self.logger.record(f"task/{k}", v / self._n)
                self._sums, self._n = {}, 0

        def evaluate(self) -> dict:
            env = self.model.get_env()
            rms = getattr(env, "obs_rms", None)
            pol = NormalizedPolicy(self.model, rms, getattr(env, "clip_obs", 10.0))
            r = rollout(pol, self._cfg, self._seeds)
            out = {k: float(np.nanmean(r.metrics[k])) for k in ("Er", "ErMax", "In", "NMax", "N_rms", "T_over", "T")}
            for k, v in out.items():
                self.logger.record(f"eval/{k}", v)
            self.logger.record("eval/terminated_fraction", float(np.mean(r.terminated)))
            return out

    return _TaskMetrics()


def latest_checkpoint(folder: Path) -> Path | None:
    best, best_n = None, -1
    for p in folder.glob("ckpt_*_steps.zip"):
        m = re.fullmatch(r"ckpt_(\d+)_steps", p.stem)
        if m and int(m.group(1)) > best_n:
            best, best_n = p, int(m.group(1))
    return best


def train(algo: str, *, timesteps: int | None = None, seed: int = 0, out: str | Path | None = None,
          config: str | Path | None = None, env_config: str | Path | None = None,
          env_overrides: dict | None = None, resume: bool = False,
          n_envs: int | None = None, checkpoint_every: int = 50_000, eval_every: int = 50_000,
          eval_episodes: int = 16, progress: bool = True, quiet: bool = False, threads: int = 1) -> Path:
    """Train and save ``model.zip`` + ``vecnormalize.pkl`` + ``run.yaml`` + ``train.json`` into ``out``.

    ``config``: hyperparameters (rl_zoo3 YAML); ``env_config``: the env (an env YAML, as for ``gym.make``),
    with ``env_overrides`` (dotted keys) on top. The resolved env config is written to ``run.yaml``.
    """
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    import torch

    torch.set_num_threads(int(threads))  # small MLPs: one thread is faster than two here (benchmarked)
    hp = load_hyperparams(algo, config)
    env_cfg = make_config(env_config, overrides=env_overrides)
    n_envs = int(n_envs or hp.pop("n_envs", 1))
    hp.pop("n_envs", None)
    total = int(timesteps or hp.pop("n_timesteps", 100_000))
    hp.pop("n_timesteps", None)
    policy = hp.pop("policy", "MlpPolicy")
    normalize = hp.pop("normalize", False)
    outdir = Path(out) if out else Path("runs") / "train" / f"{algo}-seed{seed}"
    ckdir = outdir / "checkpoints"
    if resume:
        ck = latest_checkpoint(ckdir)
        if ck is None:
            raise FileNotFoundError(f"--resume: no checkpoint in {ckdir}; train without --resume first")
    elif outdir.exists() and any(outdir.iterdir()):
        raise FileExistsError(f"{outdir} exists and is not empty: pass --resume to continue it, or another --out")
    outdir.mkdir(parents=True, exist_ok=True)
    cls = _algos()[algo]
    if resume:
        from .factory import vecnormalize_path

        norm = vecnormalize_path(ck)
        env = make_vec_env(n_envs, seed=seed + 1_000_003, config=env_cfg, norm_path=norm) if norm \
            else make_vec_env(n_envs, seed=seed + 1_000_003, config=env_cfg, normalize=False)
        model = cls.load(ck, env=env, device="cpu")
    else:
        env = make_vec_env(n_envs, seed=seed, config=env_cfg, normalize=normalize, gamma=hp.get("gamma", 0.99))
        model = cls(policy, env, seed=seed, tensorboard_log=str(outdir / "tb"), device="cpu", verbose=0, **hp)
    done = int(model.num_timesteps)
    remaining = max(total - done, 0)
    callbacks = CallbackList([
        CheckpointCallback(save_freq=max(checkpoint_every // n_envs, 1), save_path=str(ckdir), name_prefix="ckpt",
                           save_vecnormalize=bool(normalize or resume)),
        _metrics_callback(eval_every, eval_episodes, 12345, env_cfg),
    ])
    t0 = time.perf_counter()
    if remaining:
        model.learn(remaining, callback=callbacks, progress_bar=progress, reset_num_timesteps=not resume,
                    tb_log_name=algo)
    wall = time.perf_counter() - t0
    model.save(outdir / "model.zip")
    if hasattr(env, "obs_rms"):
        env.save(str(outdir / VECNORM_FILE))
    steps = int(model.num_timesteps) - done
    record = {"algo": algo, "seed": seed, "total_timesteps": int(model.num_timesteps), "n_envs": n_envs,
              "wall_seconds_this_run": wall, "env_steps_per_s": steps / wall if wall > 0 else None,
              "hyperparameters": {"policy": policy, "normalize": normalize, **hp}, "resumed": resume,
              "torch_threads": int(threads)}
    atomic_write_text(outdir / "train.json", json.dumps(record, indent=2, default=str))
    write_run_record(outdir, env_cfg, {"seed": seed}, {"train": record})
    if not quiet:
        print(f"{algo.upper()}: {model.num_timesteps} steps ({steps} this run, {wall:.0f} s, "
              f"{record['env_steps_per_s'] or 0:.0f} env-steps/s); wrote {outdir}/model.zip")
    return outdir
