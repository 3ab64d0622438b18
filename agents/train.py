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

from magnav_gym.config import ConfigError, _Loader, config_root, make_config, resolve_config_path, write_run_record
from magnav_gym.fileio import atomic_write_text
from magnav_gym.envs.reward import TERMS
from magnav_gym.registration import ENV_ID

from .factory import VECNORM_FILE, NormalizedPolicy, make_vec_env, save_normalization

CONFIG_DIR = config_root() / "agents"  # the shipped rl_zoo3-format hyperparameter files
_INFO_SCALARS = tuple(f"reward/{t}" for t in TERMS) + ("cost",)
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize")
OWN_KEYS = ("lagrangian",)  # read by magnav train only (rl_zoo3 does not know them)


def _algos():
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}


def load_hyperparams(algo: str, path: str | Path | None = None, env_id: str = ENV_ID) -> dict:
    """The ``env_id`` entry of an rl_zoo3-format YAML, checked against the algorithm's arguments."""
    algos = _algos()
    if algo not in algos:
        raise ValueError(f"unknown algorithm {algo!r}: use one of {sorted(algos)}")
    p = resolve_config_path(path) if path else CONFIG_DIR / f"{algo}.yaml"
    if not p.is_file():
        raise FileNotFoundError(f"hyperparameter file {str(p)!r} not found; pass --config PATH "
                                f"(rl_zoo3 format, keyed by {env_id!r})")
    with open(p, encoding="utf-8") as fh:
        data = yaml.load(fh, Loader=_Loader) or {}  # noqa: S506 - SafeLoader subclass
    if env_id not in data:
        raise ConfigError(f"{p}: no entry for {env_id!r} (found {sorted(data)})")
    hp = dict(data[env_id])
    valid = set(ZOO_KEYS) | set(OWN_KEYS) | set(inspect.signature(algos[algo].__init__).parameters) - {"self", "env"}
    for k in hp:
        if k not in valid:
            raise ConfigError(f"{p}: unknown hyperparameter {k!r} for {algo.upper()}; valid: "
                              f"{', '.join(sorted(valid))}")
    if isinstance(hp.get("policy_kwargs"), str):
        raise ConfigError(f"{p}: policy_kwargs must be a YAML mapping, not a string (nothing is eval'ed)")
    return hp


MC_TASK = "monte_carlo"  # the paper's Monte Carlo task: training-time "time to beat mode 3" is measured on it
CURVE_FIELDS = ("step", "wall_s", "eval_Er", "eval_ErMax", "eval_NMax", "eval_lost", "mc_Er", "mc_NMax",
                "mc_mode3_Er", "mc_mode3_NMax", "rollout_ep_rew_mean")


def _metrics_callback(eval_every: int, n_episodes: int, seed: int, env_cfg, outdir: Path, t0: float):
    """Reward terms and cost from ``info`` (means per rollout) to TensorBoard and, every ``eval_every``
    steps, ``n_episodes`` deterministic episodes on fixed seeds (never the benchmark's) of (a) the training
    env and (b) the Monte Carlo task with the policy's interface, beside mode 3 on the same seeds. Each
    evaluation appends a row to ``curve.csv`` (``CURVE_FIELDS``, wall time included)."""
    from stable_baselines3.common.callbacks import BaseCallback

    from magnav_gym.controllers import make_policy
    from magnav_gym.experiments.benchmark import load_suite, run_controller
    from magnav_gym.experiments.rollout import rollout, trial_seeds

    class _TaskMetrics(BaseCallback):
        def __init__(self):
            super().__init__()
            self._sums: dict[str, float] = {}
            self._n = 0
            self._next_eval = eval_every
            self._cfg = env_cfg
            self._seeds = trial_seeds(seed, n_episodes)
            self._mc = load_suite().task(MC_TASK)
            ref = run_controller(make_policy("mode3", self._mc.config), self._mc, self._seeds)
            self._mode3 = {k: float(np.nanmean(ref[k])) for k in ("Er", "NMax")}
            self._curve = outdir / "curve.csv"
            self._rows = self._curve.read_text().splitlines()[1:] if self._curve.is_file() else []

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
            from magnav_gym.fileio import atomic_write_text

            env = self.model.get_env()
            rms = getattr(env, "obs_rms", None)
            pol = NormalizedPolicy(self.model, rms, getattr(env, "clip_obs", 10.0))
            r = rollout(pol, self._cfg, self._seeds)
            out = {k: float(np.nanmean(r.metrics[k])) for k in ("Er", "ErMax", "In", "NMax", "N_rms", "T_over", "T")}
            for k, v in out.items():
                self.logger.record(f"eval/{k}", v)
            self.logger.record("eval/terminated_fraction", float(np.mean(r.terminated)))
            mc = run_controller(pol, self._mc, self._seeds, interface=self._cfg)
            for k in ("Er", "NMax"):
                self.logger.record(f"eval_mc/{k}", float(np.nanmean(mc[k])))
            buf = getattr(self.model, "ep_info_buffer", None) or []
            ret = float(np.mean([e["r"] for e in buf])) if buf else float("nan")
            row = (self.num_timesteps, time.perf_counter() - t0, out["Er"], out["ErMax"], out["NMax"],
                   float(np.mean(r.terminated)), float(np.nanmean(mc["Er"])), float(np.nanmean(mc["NMax"])),
                   self._mode3["Er"], self._mode3["NMax"], ret)
            self._rows.append(",".join(repr(float(v)) for v in row))
            atomic_write_text(self._curve, ",".join(CURVE_FIELDS) + "\n" + "\n".join(self._rows) + "\n")
            return out

    return _TaskMetrics()


def _checkpoint_callback(every: int, folder: Path):
    """Every ``every`` env steps: the model (``ckpt_<n>_steps.zip``) and its normalisation statistics
    (``ckpt_vecnormalize_<n>_steps.json``), each written atomically, statistics first, so a kill during a
    save never leaves a checkpoint whose files do not belong together."""
    from stable_baselines3.common.callbacks import BaseCallback

    from magnav_gym.fileio import atomic_write

    from .factory import save_normalization

    class _Checkpoints(BaseCallback):
        def __init__(self):
            super().__init__()
            self._next = every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self._next:
                self._next += every
                self.save()
            return True

        def save(self) -> None:
            n = self.num_timesteps
            folder.mkdir(parents=True, exist_ok=True)
            env = self.model.get_env()
            if hasattr(env, "obs_rms"):
                save_normalization(env, folder / f"ckpt_vecnormalize_{n}_steps.json")
            atomic_write(folder / f"ckpt_{n}_steps.zip", lambda fh: self.model.save(fh))

    return _Checkpoints()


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
    from stable_baselines3.common.callbacks import CallbackList

    from magnav_gym.fileio import atomic_write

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
    lag_cfg = hp.pop("lagrangian", None)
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
    lagrangian = None
    if lag_cfg is not None:
        from .lagrangian import LagrangianCallback, LagrangianParams, last_lambda

        if not isinstance(lag_cfg, dict):
            raise ConfigError(f"lagrangian: expected a mapping {{budget, lr, init}}, got {lag_cfg!r}")
        try:
            lagrangian = LagrangianParams(**lag_cfg)
        except TypeError as exc:
            raise ConfigError(f"lagrangian: {exc} (keys: budget, lr, init)") from None
        lagrangian.validate()
        if resume and last_lambda(outdir) is not None:
            lagrangian = LagrangianParams(lagrangian.budget, lagrangian.lr, last_lambda(outdir))
    if resume:
        from .factory import vecnormalize_path

        norm = vecnormalize_path(ck, ".json")
        env = make_vec_env(n_envs, seed=seed + 1_000_003, config=env_cfg, norm_path=norm, lagrangian=lagrangian) \
            if norm else make_vec_env(n_envs, seed=seed + 1_000_003, config=env_cfg, normalize=False,
                                      lagrangian=lagrangian)
        model = cls.load(ck, env=env, device="cpu")  # our own checkpoint (pickled optimizer state inside)
    else:
        env = make_vec_env(n_envs, seed=seed, config=env_cfg, normalize=normalize, gamma=hp.get("gamma", 0.99),
                           lagrangian=lagrangian)
        model = cls(policy, env, seed=seed, tensorboard_log=str(outdir / "tb"), device="cpu", verbose=0, **hp)
    t0 = time.perf_counter()
    done = int(model.num_timesteps)
    remaining = max(total - done, 0)
    callbacks = CallbackList([
        _checkpoint_callback(checkpoint_every, ckdir),
        _metrics_callback(eval_every, eval_episodes, 12345, env_cfg, outdir, t0),
    ] + ([LagrangianCallback(outdir)] if lagrangian is not None else []))
    if remaining:
        model.learn(remaining, callback=callbacks, progress_bar=progress, reset_num_timesteps=not resume,
                    tb_log_name=algo)
    wall = time.perf_counter() - t0
    if hasattr(env, "obs_rms"):
        save_normalization(env, outdir / VECNORM_FILE)
    atomic_write(outdir / "model.zip", lambda fh: model.save(fh))
    steps = int(model.num_timesteps) - done
    record = {"algo": algo, "seed": seed, "total_timesteps": int(model.num_timesteps), "n_envs": n_envs,
              "wall_seconds_this_run": wall, "env_steps_per_s": steps / wall if wall > 0 else None,
              "hyperparameters": {"policy": policy, "normalize": normalize, **hp,
                                  **({"lagrangian": lag_cfg} if lag_cfg is not None else {})}, "resumed": resume,
              "torch_threads": int(threads)}
    atomic_write_text(outdir / "train.json", json.dumps(record, indent=2, default=str))
    write_run_record(outdir, env_cfg, {"seed": seed}, {"train": record})
    if not quiet:
        print(f"{algo.upper()}: {model.num_timesteps} steps ({steps} this run, {wall:.0f} s, "
              f"{record['env_steps_per_s'] or 0:.0f} env-steps/s); wrote {outdir}/model.zip")
    return outdir


def parse_seeds(spec: str) -> list[int]:
    """'0-4' -> [0, 1, 2, 3, 4]; '0,3,7' -> [0, 3, 7]; '5' -> [5]."""
    out: list[int] = []
    try:
        for part in str(spec).split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-", 1))
                if hi < lo:
                    raise ValueError
                out += list(range(lo, hi + 1))
            elif part:
                out.append(int(part))
    except ValueError:
        raise ValueError(f"--seeds {spec!r}: use a range '0-4' or a list '0,1,2' of non-negative integers") from None
    if not out or min(out) < 0 or len(set(out)) != len(out):
        raise ValueError(f"--seeds {spec!r}: non-negative, distinct integers, e.g. 0-4")
    if len(out) > 1000:
        raise ValueError(f"--seeds {spec!r}: at most 1000 seeds")
    return out


def train_seeds(algo: str, seeds: list[int], *, out: str | Path | None = None, quiet: bool = False,
                **kwargs) -> Path:
    """Train one run per seed into ``out/seed<k>/`` (same config, seeds from ``parse_seeds``) and write
    ``out/recipe.json`` (algorithm, seeds, config files, wall time per seed). A seed whose folder already
    holds a finished model is kept (so an interrupted multi-seed run continues where it stopped)."""
    outdir = Path(out) if out else Path("runs") / "train" / f"{algo}-seeds"
    outdir.mkdir(parents=True, exist_ok=True)
    walls = {}
    for s in seeds:
        run = outdir / f"seed{s}"
        if (run / "model.zip").is_file() and (run / "train.json").is_file():
            if not quiet:
                print(f"seed {s}: finished earlier ({run}), kept")
        else:
            resume = latest_checkpoint(run / "checkpoints") is not None
            train(algo, seed=s, out=run, quiet=quiet, resume=resume, **kwargs)
        walls[s] = json.loads((run / "train.json").read_text())["wall_seconds_this_run"]
    rec = {"algo": algo, "seeds": seeds, "config": str(kwargs.get("config") or CONFIG_DIR / f"{algo}.yaml"),
           "env_config": str(kwargs.get("env_config")), "timesteps": kwargs.get("timesteps"),
           "wall_seconds_per_seed": walls}
    atomic_write_text(outdir / "recipe.json", json.dumps(rec, indent=2, default=str))
    return outdir
