"""Train Stable-Baselines3 PPO or SAC, or sb3-contrib's TQC, on MagNav-v0: ``magnav train --algo ppo|sac|tqc``.

Hyperparameters come from ``configs/agents/<algo>.yaml`` in rl_zoo3's format (keyed by env id), so
``python -m rl_zoo3.train --algo ppo --env MagNav-v0 --gym-packages magnav_gym --conf-file
configs/agents/ppo.yaml`` reads the same file (add ``--eval-env-kwargs`` with the recipe's env: the zoo
does not pass the yaml's ``env_kwargs`` to its evaluation env; README, "rl_zoo3"). Training runs on the batched plant (one compiled call
for all envs) under ``VecNormalize``; every checkpoint saves the model and its normalisation statistics;
``--resume`` continues from the last checkpoint with the step counter intact. TensorBoard gets SB3's own
scalars plus the reward terms and cost from ``info`` (``task/...``) and, under ``eval/``, the task metrics
(Er, ErMax, In, NMax, N_rms, T_over) and the episode cost (``eval/cost``) of periodic evaluation episodes on
fixed seeds.
"""

from __future__ import annotations

import inspect
import json
import re
import time
from pathlib import Path

import numpy as np
import yaml

from magnav_gym.config import (
    ConfigError,
    _Loader,
    config_root,
    make_config,
    resolve_config_path,
    write_run_record,
)
from magnav_gym.envs.reward import TERMS
from magnav_gym.fileio import atomic_write_bytes, atomic_write_text
from magnav_gym.params import UserInputError
from magnav_gym.registration import ENV_ID

from .factory import VECNORM_FILE, NormalizedPolicy, make_vec_env, save_normalization

CONFIG_DIR = config_root() / "agents"  # the shipped rl_zoo3-format hyperparameter files
_INFO_SCALARS = tuple(f"reward/{t}" for t in TERMS) + ("cost",)
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs")
ENV_KWARGS = ("config", "overrides", "profile", "scenario")  # the env_kwargs magnav train understands
OWN_KEYS = ("lagrangian",)  # read by magnav train only (rl_zoo3 does not know them)


def _algos():
    from stable_baselines3 import PPO, SAC

    algos = {"ppo": PPO, "sac": SAC}
    try:  # TQC (SAC with distributional critics) lives in sb3-contrib, part of the [rl] extra
        from sb3_contrib import TQC
    except ImportError:
        pass
    else:
        algos["tqc"] = TQC
    return algos


def policy_classes(algo: str) -> dict:
    """The policy classes beyond ``MlpPolicy`` that a recipe for ``algo`` may name (``magnav_agents.networks``)."""
    from .networks import POLICIES

    return POLICIES.get(algo, {})


def load_hyperparams(algo: str, path: str | Path | dict | None = None, env_id: str = ENV_ID) -> dict:
    """The ``env_id`` entry of an rl_zoo3-format YAML (or of such a mapping), checked against the
    algorithm's arguments."""
    algos = _algos()
    if algo == "tqc" and algo not in algos:
        raise UserInputError("--algo tqc needs sb3-contrib: pip install 'magnav-gym[rl]' (or sb3-contrib)")
    if algo not in algos:
        raise UserInputError(f"unknown algorithm {algo!r}: use one of {sorted(algos)}")
    if isinstance(path, dict):
        p, data = Path("<mapping>"), path
    else:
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
    policies = ["MlpPolicy", *policy_classes(algo)]
    if hp.get("policy", "MlpPolicy") not in policies:
        raise ConfigError(f"{p}: unknown policy {hp['policy']!r} for {algo.upper()}; use one of {policies} "
                          "(magnav_agents.networks)")
    ek = hp.get("env_kwargs")
    if ek is not None and (not isinstance(ek, dict) or set(ek) - set(ENV_KWARGS)):
        raise ConfigError(f"{p}: env_kwargs must be a mapping with keys among {ENV_KWARGS}, got {ek!r}")
    return hp


MC_TASK = "monte_carlo"  # the paper's Monte Carlo task: training-time "time to beat mode 3" is measured on it
CURVE_FIELDS = ("step", "wall_s", "eval_Er", "eval_ErMax", "eval_NMax", "eval_lost", "mc_Er", "mc_NMax",
                "mc_mode3_Er", "mc_mode3_NMax", "rollout_ep_rew_mean")


def _metrics_callback(eval_every: int, n_episodes: int, seed: int, env_cfg, outdir: Path, t0: float,
                      on_eval=None):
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

        def _on_training_start(self) -> None:  # a resumed run evaluates on the same grid as a fresh one
            if eval_every:
                self._next_eval = (self.num_timesteps // eval_every + 1) * eval_every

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
            # the episode's safety cost (the sum of info["cost"]; MagNav-LowLoad-v0's budget is per episode)
            self.logger.record("eval/cost", float(np.mean(r.cost)))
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
            if on_eval is not None:
                on_eval(dict(zip(CURVE_FIELDS, row)))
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

        def _on_training_start(self) -> None:  # after a resume: the next multiple of ``every``, not every step
            self._next = (self.num_timesteps // every + 1) * every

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
            for old in checkpoints(folder)[KEEP_CHECKPOINTS:]:  # bounded disk use, however frequent
                old.unlink(missing_ok=True)
                old.with_name(old.name.replace("ckpt_", "ckpt_vecnormalize_").replace(".zip", ".json")).unlink(
                    missing_ok=True)

    return _Checkpoints()


def checkpoints(folder: Path) -> list[Path]:
    """The checkpoints of a run, newest first."""
    found = []
    for p in folder.glob("ckpt_*_steps.zip"):
        m = re.fullmatch(r"ckpt_(\d+)_steps", p.stem)
        if m:
            found.append((int(m.group(1)), p))
    return [p for _, p in sorted(found, reverse=True)]


def latest_checkpoint(folder: Path) -> Path | None:
    ck = checkpoints(folder)
    return ck[0] if ck else None


def _readable_checkpoint(ck: Path, normalize: bool) -> tuple[int, Path | None] | None:
    """(num_timesteps, normalisation file) of a checkpoint if its files are whole, else None."""
    import zipfile

    from .factory import load_normalization, vecnormalize_path

    try:
        with zipfile.ZipFile(ck) as zf:
            data = json.loads(zf.read("data"))
            zf.testzip()
        steps = int(data["num_timesteps"])
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    norm = vecnormalize_path(ck, ".json")
    if normalize:
        if norm is None:
            return None
        try:
            load_normalization(norm)
        except ValueError:
            return None
    return steps, norm


MAX_TIMESTEPS = 10**10
KEEP_CHECKPOINTS = 5  # the newest checkpoints kept (older ones are deleted as new ones are written)


def _check_args(timesteps, n_envs, checkpoint_every, eval_every, eval_episodes, threads) -> None:
    def bad(name, v, rule):
        raise ConfigError(f"{name} = {v!r}: {rule}")

    if timesteps is not None and not 1 <= int(timesteps) <= MAX_TIMESTEPS:
        bad("--timesteps", timesteps, f"an integer in 1..{MAX_TIMESTEPS:.0e} env steps")
    if n_envs is not None and not 1 <= int(n_envs) <= 4096:
        bad("--n-envs", n_envs, "an integer in 1..4096")
    if not 100 <= int(checkpoint_every) <= MAX_TIMESTEPS:
        bad("--checkpoint-every", checkpoint_every, f"an integer in 100..{MAX_TIMESTEPS:.0e} env steps")
    if not (int(eval_every) == 0 or 100 <= int(eval_every) <= MAX_TIMESTEPS):
        bad("--eval-every", eval_every, "0 (no evaluation) or at least 100 env steps")
    if not 1 <= int(eval_episodes) <= 1000:
        bad("eval_episodes", eval_episodes, "an integer in 1..1000")
    if not 1 <= int(threads) <= 256:
        bad("--threads", threads, "an integer in 1..256")


def _start_record(algo: str, hp: dict, env_cfg) -> dict:
    """What a resumed run must share with the run it continues (checked on --resume)."""
    from magnav_gym import __version__
    from magnav_gym.config import to_dict

    return {"algo": algo, "hyperparameters": json.loads(json.dumps(hp, default=str)), "env": to_dict(env_cfg),
            "magnav_gym": __version__}


def differences(was, now, prefix: str = "") -> list[str]:
    """The dotted keys where two records differ, each as ``key: <was> -> <now>``."""
    if isinstance(was, dict) and isinstance(now, dict):
        return [d for k in sorted(set(was) | set(now), key=str)
                for d in differences(was.get(k, "<absent>"), now.get(k, "<absent>"), f"{prefix}{k}.")]
    return [] if was == now else [f"{prefix.rstrip('.')}: {was!r} -> {now!r}"]


def _named(diff: list[str], most: int = 3) -> str:
    return "; ".join(diff[:most]) + (f"; and {len(diff) - most} more" if len(diff) > most else "")


def _check_resume(outdir: Path, start: dict) -> None:
    f = outdir / "train_start.json"
    if not f.is_file():
        raise FileNotFoundError(f"--resume: {outdir} is not a run folder of `magnav train` (no train_start.json); "
                                "train without --resume, or pass the run's folder as --out")
    was = json.loads(f.read_text())
    for key, what, fix in (("algo", "algorithm", "--algo"), ("hyperparameters", "hyperparameters", "--config"),
                           ("env", "env config", "--env-config"), ("magnav_gym", "magnav-gym version", "")):
        if was.get(key) != start[key]:
            how = f"pass the same {fix} as the first run (see {f})" if fix else \
                f"resume with magnav-gym {was.get(key)}, or train again into another --out"
            raise ConfigError(f"--resume: the {what} differs from the one {outdir} was started with "
                              f"({_named(differences(was.get(key), start[key], key + '.'))}): {how}")


def resolve_run(algo: str, *, config=None, env_config=None, env_overrides: dict | None = None,
                n_envs: int | None = None, timesteps: int | None = None, seed: int = 0) -> dict:
    """What a run of ``train`` with these arguments trains: the algorithm's keyword arguments (``hp``), the
    resolved env config, ``n_envs``, the ``total`` env steps, ``policy``, ``normalize``, ``lagrangian`` and the
    ``start`` record (``train_start.json``: what a resumed run or another seed of a multi-seed run must share)."""
    hp = load_hyperparams(algo, config)
    env_kwargs = hp.pop("env_kwargs", None) or {}
    if env_config is None:  # the recipe's own env (the one rl_zoo3 trains in too, through env_kwargs)
        env_config = env_kwargs.get("config")
        env_overrides = {**(env_kwargs.get("overrides") or {}), **(env_overrides or {})}
    env_cfg = make_config(env_config, profile_name=env_kwargs.get("profile") if env_config is None else None,
                          scenario_name=env_kwargs.get("scenario") if env_config is None else None,
                          overrides=env_overrides or None)
    n_envs = int(n_envs or hp.pop("n_envs", 1))
    hp.pop("n_envs", None)
    total = int(timesteps or hp.pop("n_timesteps", 100_000))
    hp.pop("n_timesteps", None)
    policy = hp.pop("policy", "MlpPolicy")
    normalize = hp.pop("normalize", False)
    lag_cfg = hp.pop("lagrangian", None)
    start = _start_record(algo, {"policy": policy, "normalize": normalize, "n_envs": n_envs, "seed": seed, **hp,
                                 **({"lagrangian": lag_cfg} if lag_cfg is not None else {})}, env_cfg)
    return {"hp": hp, "env_cfg": env_cfg, "n_envs": n_envs, "total": total, "policy": policy,
            "normalize": normalize, "lagrangian": lag_cfg, "start": start}


def first_update(algo: str, hp: dict, n_envs: int) -> tuple[int, int, str]:
    """(env steps after which the first gradient update is made, env steps collected per round, how) for the
    algorithm's keyword arguments ``hp`` on ``n_envs`` envs. PPO collects rollouts of n_steps x n_envs steps and
    updates after each; SAC and TQC collect train_freq vector steps per round and update after a round once
    more than learning_starts steps are in (SB3's rule)."""
    params = inspect.signature(_algos()[algo].__init__).parameters

    def get(k):
        return hp.get(k, params[k].default)

    if "learning_starts" not in params:
        chunk = int(get("n_steps")) * n_envs
        return chunk, chunk, f"one rollout is n_steps {int(get('n_steps'))} x n_envs {n_envs} = {chunk} env steps"
    tf = get("train_freq")
    freq, unit = tuple(tf) if isinstance(tf, (list, tuple)) else (tf, "step")
    starts = int(get("learning_starts"))
    if unit != "step":
        return starts + 1, 1, f"learning_starts is {starts}, then whole episodes"
    chunk = int(freq) * n_envs
    first = (starts // chunk + 1) * chunk
    return first, chunk, (f"learning_starts is {starts} and updates come every train_freq {int(freq)} x n_envs "
                          f"{n_envs} = {chunk} env steps")


def _check_budget(algo: str, hp: dict, n_envs: int, total: int) -> None:
    """A budget below one update would train nothing (PPO would round it up to a whole rollout)."""
    first, _, how = first_update(algo, hp, n_envs)
    if total < first:
        raise ConfigError(f"--timesteps {total}: below one {algo.upper()} update ({how}, so the first update "
                          f"comes after {first}); pass --timesteps {first} or more")


def _steps_in_name(ck: Path) -> int:
    return int(re.fullmatch(r"ckpt_(\d+)_steps", ck.stem).group(1))


def _final_model(outdir: Path, normalize: bool) -> tuple[int, Path | None] | None:
    """(env steps, statistics file) of a finished run's model.zip (train.json written after it), if whole."""
    if not ((outdir / "train.json").is_file() and (outdir / "model.zip").is_file()):
        return None
    return _readable_checkpoint(outdir / "model.zip", normalize)


def train(algo: str, *, timesteps: int | None = None, seed: int = 0, out: str | Path | None = None,
          config: str | Path | None = None, env_config: str | Path | None = None,
          env_overrides: dict | None = None, resume: bool = False,
          n_envs: int | None = None, checkpoint_every: int = 50_000, eval_every: int = 50_000,
          eval_episodes: int = 16, progress: bool = True, quiet: bool = False, threads: int = 1,
          on_eval=None) -> Path:
    """Train and save ``model.zip`` + ``vecnormalize.json`` + ``run.yaml`` + ``train.json`` into ``out``.

    ``config``: hyperparameters (rl_zoo3 YAML); ``env_config``: the env (an env YAML, as for ``gym.make``),
    with ``env_overrides`` (dotted keys) on top. The resolved env config is written to ``run.yaml``.

    Faults: checkpoints and the final files are written atomically; Ctrl-C saves a checkpoint and says how
    to resume; ``resume=True`` continues from the newest whole checkpoint (a damaged one is skipped with a
    warning; a run killed before its first checkpoint starts again in its folder), and refuses when the
    algorithm, hyperparameters, env config or magnav-gym version differ from the run's first start.
    Resuming restores the weights and optimiser states (no pickle is loaded); SAC refills its replay buffer.
    ``on_eval(row)``: called with each training-time evaluation (the ``curve.csv`` row as a dict).
    """
    import warnings

    import torch
    from stable_baselines3.common.callbacks import CallbackList

    from magnav_gym.fileio import atomic_write

    _check_args(timesteps, n_envs, checkpoint_every, eval_every, eval_episodes, threads)
    torch.set_num_threads(int(threads))  # small MLPs: one thread is faster than two here (benchmarked)
    r = resolve_run(algo, config=config, env_config=env_config, env_overrides=env_overrides, n_envs=n_envs,
                    timesteps=timesteps, seed=seed)
    hp, env_cfg, n_envs, total, normalize, lag_cfg, start = (r["hp"], r["env_cfg"], r["n_envs"], r["total"],
                                                              r["normalize"], r["lagrangian"], r["start"])
    _check_args(total, n_envs, checkpoint_every, eval_every, eval_episodes, threads)
    _check_budget(algo, hp, n_envs, total)
    policy_cls = policy_classes(algo).get(r["policy"], r["policy"])  # the record keeps the name; SB3 the class
    outdir = (Path(out) if out else Path("runs") / "train" / f"{algo}-seed{seed}").resolve()
    ckdir = outdir / "checkpoints"
    ck = None
    if resume:
        if outdir.exists() and not outdir.is_dir():
            raise ConfigError(f"--resume: {outdir} is a file, not a run folder; pass the folder of the run to resume")
        if not outdir.is_dir():
            raise FileNotFoundError(f"--resume: {outdir} does not exist; train without --resume first")
        _check_resume(outdir, start)
        final = _final_model(outdir, bool(normalize))
        if final is not None and final[0] >= total:
            if not quiet:
                print(f"--resume: {outdir} is finished ({final[0]} env steps, --timesteps {total}): nothing to "
                      "train, model.zip left as it is (pass a larger --timesteps to train it further)")
            return outdir
        newest = max((_steps_in_name(c) for c in checkpoints(ckdir)), default=-1)
        if final is not None and final[0] > newest:  # the finished model is the newest state: train on from it
            ck = outdir / "model.zip"
        for cand in checkpoints(ckdir) if ck is None else ():
            ok = _readable_checkpoint(cand, bool(normalize))
            if ok is not None:
                ck = cand
                break
            warnings.warn(f"checkpoint {cand.name} is damaged or lacks its normalisation file: skipped, using an "
                          "older one", stacklevel=2)
        if ck is None and not quiet:
            print(f"--resume: no usable checkpoint in {ckdir}: starting this run again in {outdir}")
    else:
        from magnav_gym.fileio import output_dir

        # the one output rule: the folder is claimed atomically (two runs given the same --out cannot share it)
        # and a non-empty one is refused; what --resume continues is checked against train_start.json
        output_dir(outdir, outdir.name, command="train", offers=("--resume",))
        atomic_write_text(outdir / "train_start.json", json.dumps(start, indent=2))
    cls = _algos()[algo]
    lagrangian = None
    callbacks_extra = []
    if lag_cfg is not None:
        import dataclasses

        from .lagrangian import LagrangianCallback, LagrangianParams, last_state

        keys = ", ".join(f.name for f in dataclasses.fields(LagrangianParams))
        if not isinstance(lag_cfg, dict):
            raise ConfigError(f"lagrangian: expected a mapping {{{keys}}}, got {lag_cfg!r}")
        try:
            lagrangian = LagrangianParams(**{k: float(v) for k, v in lag_cfg.items()})
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"lagrangian: {exc} (keys: {keys}; numbers)") from None
        lagrangian.validate()
        if ck is not None and last_state(outdir) is not None:  # the integral carries on; lambda follows it
            lagrangian = dataclasses.replace(lagrangian, init=last_state(outdir)[1])
        callbacks_extra.append(LagrangianCallback(outdir))
    if ck is not None:
        steps, norm = _readable_checkpoint(ck, bool(normalize))
        kw = dict(seed=seed + 1_000_003, config=env_cfg, lagrangian=lagrangian)
        env = make_vec_env(n_envs, norm_path=norm, **kw) if norm else make_vec_env(n_envs, normalize=False, **kw)
        model = cls(policy_cls, env, seed=seed, tensorboard_log=str(outdir / "tb"), device="cpu", verbose=0, **hp)
        _restore(model, ck)
        model.num_timesteps = steps
    else:
        env = make_vec_env(n_envs, seed=seed, config=env_cfg, normalize=normalize, gamma=hp.get("gamma", 0.99),
                           lagrangian=lagrangian)
        model = cls(policy_cls, env, seed=seed, tensorboard_log=str(outdir / "tb"), device="cpu", verbose=0, **hp)
    t0 = time.perf_counter()
    done = int(model.num_timesteps)
    remaining = max(total - done, 0)
    ckcb = _checkpoint_callback(checkpoint_every, ckdir)
    callbacks = CallbackList([ckcb, _metrics_callback(eval_every, eval_episodes, 12345, env_cfg, outdir, t0,
                                                      on_eval)] + callbacks_extra)
    if remaining:
        try:
            model.learn(remaining, callback=callbacks, progress_bar=progress, reset_num_timesteps=ck is None,
                        tb_log_name=algo)
        except KeyboardInterrupt:
            ckcb.model = model
            ckcb.save()
            raise KeyboardInterrupt(f"interrupted at {model.num_timesteps} env steps (checkpoint saved): resume with "
                                    f"the same command and --resume --out {outdir}") from None
    wall = time.perf_counter() - t0
    if hasattr(env, "obs_rms"):
        save_normalization(env, outdir / VECNORM_FILE)
    atomic_write(outdir / "model.zip", lambda fh: model.save(fh))
    steps = int(model.num_timesteps) - done
    earlier = json.loads((outdir / "train.json").read_text()).get("runs", []) if (outdir / "train.json").is_file() \
        else []
    this = {"from_checkpoint": ck.name if ck is not None else None, "env_steps": steps, "wall_seconds": wall}
    record = {"algo": algo, "seed": seed, "total_timesteps": int(model.num_timesteps), "timesteps": total,
              "n_envs": n_envs,
              "wall_seconds_this_run": wall, "env_steps_per_s": steps / wall if wall > 0 else None,
              "hyperparameters": start["hyperparameters"], "resumed": ck is not None,
              "torch_threads": int(threads), "runs": earlier + [this]}
    atomic_write_text(outdir / "train.json", json.dumps(record, indent=2, default=str))
    write_run_record(outdir, env_cfg, {"seed": seed}, {"train": record})
    if not quiet:
        print(f"{algo.upper()}: {model.num_timesteps} steps ({steps} this run, {wall:.0f} s, "
              f"{record['env_steps_per_s'] or 0:.0f} env-steps/s); wrote {outdir}/model.zip")
    return outdir


def _restore(model, ck: Path) -> None:
    """Weights, optimiser states and torch variables (SAC's entropy coefficient) of a checkpoint, loaded with
    ``torch.load(weights_only=True)`` by SB3's own zip reader (no pickled object is read)."""
    from stable_baselines3.common.save_util import load_from_zip_file

    _, params, variables = load_from_zip_file(str(ck), device="cpu", load_data=False)
    model.set_parameters(params, exact_match=True, device="cpu")
    for name, value in (variables or {}).items():
        obj = model
        *path, last = f"{name}.data".split(".")
        for part in path:
            obj = getattr(obj, part)
        setattr(obj, last, value.data)


def _check_writable(folder: Path) -> None:
    """Create ``folder`` and write a probe file now, so an unwritable --out fails before any work."""
    blocker = next((p for p in (folder, *folder.parents) if p.exists()), None)
    if blocker is not None and not blocker.is_dir():
        raise ConfigError(f"--out {folder}: {blocker} is a file, not a folder; pass a folder path")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write-probe"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"--out {folder}: cannot write there ({exc.strerror}); pass a writable folder") from None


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
        raise UserInputError(f"--seeds {spec!r}: use a range '0-4' or a list '0,1,2' of non-negative integers") from None
    if not out or min(out) < 0 or len(set(out)) != len(out):
        raise UserInputError(f"--seeds {spec!r}: non-negative, distinct integers, e.g. 0-4")
    if len(out) > 1000:
        raise UserInputError(f"--seeds {spec!r}: at most 1000 seeds")
    return out


SEEDS_FILE = "train_seeds.json"  # what every seed of a multi-seed run shares (written before the first seed)


def _seedless(start: dict) -> dict:
    return {**start, "hyperparameters": {k: v for k, v in start["hyperparameters"].items() if k != "seed"}}


def _check_seeds_folder(outdir: Path, algo: str, kwargs: dict) -> dict:
    """The settings every seed of a multi-seed run into ``outdir`` shares, after checking that ``outdir`` is
    empty or a multi-seed run of those settings: its ``train_seeds.json`` and every ``seed<k>/train_start.json``
    must match, and a finished seed must have been trained for the same --timesteps."""
    rk = {k: kwargs.get(k) for k in ("config", "env_config", "env_overrides", "n_envs", "timesteps")}
    run = resolve_run(algo, seed=0, **rk)
    _check_budget(algo, run["hp"], run["n_envs"], run["total"])
    settings = json.loads(json.dumps({"algo": algo, "start": _seedless(run["start"]), "timesteps": run["total"]},
                                     default=str))  # as it reads back from the files it is compared with
    if not outdir.is_dir() or not any(outdir.iterdir()):
        return settings
    fix = "pass the settings of that run, or another --out"
    marker = outdir / SEEDS_FILE
    seeds = {int(m.group(1)): d for d in outdir.iterdir() if (m := re.fullmatch(r"seed(\d+)", d.name))
             and (d / "train_start.json").is_file()}
    if not (marker.is_file() or (outdir / "recipe.json").is_file() or seeds):
        raise FileExistsError(f"--out {outdir} is not empty and is not a multi-seed run of `magnav train` (no "
                              f"{SEEDS_FILE}, recipe.json or seed<k>/train_start.json): pass an empty or new --out")
    if marker.is_file():
        diff = differences(json.loads(marker.read_text()), settings)
        if diff:
            raise ConfigError(f"--out {outdir} is a multi-seed run of other settings ({_named(diff)}; see "
                              f"{marker}): {fix}")
    _, chunk, _ = first_update(algo, run["hp"], run["n_envs"])
    for k, d in sorted(seeds.items()):
        was = json.loads((d / "train_start.json").read_text())
        diff = differences(_seedless(was), settings["start"])
        if diff:
            raise ConfigError(f"seed {k} in {d} was trained with other settings ({_named(diff)}): {fix}")
        if (d / "model.zip").is_file() and (d / "train.json").is_file():
            rec = json.loads((d / "train.json").read_text())
            asked = rec.get("timesteps")
            if asked is None:  # recorded since issue 26; before, the steps trained (whole rounds) tell
                same = run["total"] <= int(rec["total_timesteps"]) < run["total"] + chunk
            else:
                same = int(asked) == run["total"]
            if not same:
                raise ConfigError(f"seed {k} in {d} was trained for {asked or rec['total_timesteps']} env steps, "
                                  f"not --timesteps {run['total']}: {fix}")
    return settings


def train_seeds(algo: str, seeds: list[int], *, out: str | Path | None = None, quiet: bool = False,
                backend=None, **kwargs) -> Path:
    """Train one run per seed into ``out/seed<k>/`` (same config, seeds from ``parse_seeds``) and write
    ``out/recipe.json`` (algorithm, seeds, config files, wall time per seed). A seed whose folder already
    holds a finished model is kept (so an interrupted multi-seed run continues where it stopped), but only
    when it was trained with the same settings: a non-empty ``out`` that is not a multi-seed run of the same
    algorithm, hyperparameters, env config, magnav-gym version and --timesteps is refused before anything
    is trained or written (``_check_seeds_folder``).

    ``backend`` (``experiments.execution``): with Ray, each seed is a task that trains on a worker (in the
    worker's temporary folder) and returns the run's files, which this process writes into ``out``; the
    configs travel as data, so workers need only the installed package."""
    outdir = (Path(out) if out else Path("runs") / "train" / f"{algo}-seeds").resolve()
    settings = _check_seeds_folder(outdir, algo, kwargs)
    _check_writable(outdir)
    if not (outdir / SEEDS_FILE).is_file():
        atomic_write_text(outdir / SEEDS_FILE, json.dumps(settings, indent=2, default=str))
    todo = [s for s in seeds if not ((outdir / f"seed{s}" / "model.zip").is_file()
                                     and (outdir / f"seed{s}" / "train.json").is_file())]
    if not quiet:
        for s in sorted(set(seeds) - set(todo)):
            print(f"seed {s}: finished earlier ({outdir / f'seed{s}'}), kept")
    if backend is not None and backend.name != "local" and todo:
        from magnav_gym.config import to_dict

        with open(resolve_config_path(kwargs["config"]) if kwargs.get("config") else CONFIG_DIR / f"{algo}.yaml",
                  encoding="utf-8") as fh:
            hp_data = yaml.load(fh, Loader=_Loader)  # noqa: S506 - SafeLoader subclass
        env = kwargs.get("env_config")
        unit_kw = dict(kwargs, config=hp_data, env_config=to_dict(make_config(env)) if env is not None else None)
        units = [{"algo": algo, "seed": s, "kwargs": unit_kw} for s in todo]
        for unit, files in backend.map(train_unit, units):
            run = outdir / f"seed{unit['seed']}"
            for rel, data in files.items():
                atomic_write_bytes(run / rel, data)
            if not quiet:
                print(f"seed {unit['seed']}: trained on the cluster, wrote {run}")
    else:
        for s in todo:
            run = outdir / f"seed{s}"
            resume = (run / "train_start.json").is_file()  # an interrupted seed continues
            train(algo, seed=s, out=run, quiet=quiet, resume=resume, **kwargs)
    walls = {s: json.loads((outdir / f"seed{s}" / "train.json").read_text())["wall_seconds_this_run"] for s in seeds}
    rec = {"algo": algo, "seeds": seeds, "config": str(kwargs.get("config") or CONFIG_DIR / f"{algo}.yaml"),
           # None: the env is the hyperparameter file's env_kwargs (its run.yaml holds the resolved env)
           "env_config": str(kwargs["env_config"]) if kwargs.get("env_config") else None,
           "timesteps": kwargs.get("timesteps"),
           "wall_seconds_per_seed": walls}
    atomic_write_text(outdir / "recipe.json", json.dumps(rec, indent=2, default=str))
    return outdir


def train_unit(unit: dict) -> dict[str, bytes]:
    """One training seed as a work unit: train in a temporary folder and return the run's files (without
    checkpoints) as {relative path: bytes}."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="magnav-train-") as d:
        run = Path(d) / "run"
        train(unit["algo"], seed=int(unit["seed"]), out=run, quiet=True, progress=False, **unit["kwargs"])
        return {str(f.relative_to(run)): f.read_bytes() for f in run.rglob("*")
                if f.is_file() and "checkpoints" not in f.relative_to(run).parts}
