"""Hyperparameter search with Ray Tune: ``magnav tune --algo ppo|sac``.

Each trial trains with hyperparameters sampled by Optuna (TPE) from the search space of a config file
(``configs/tune/<algo>.yaml``: a ``base`` rl_zoo3-format file plus the searched ``space``), reporting after
every training-time evaluation the objective on the paper's Monte Carlo task (16 episodes on seeds neither
training nor the benchmark uses, beside mode 3 on the same episodes):

    score = (Er_mode3 / Er + NMax_mode3 / NMax) / 2        (> 1: better than mode 3 on both, on average)

An ASHA scheduler stops trials whose score lags (``grace`` evaluations first). The best trial's
hyperparameters are written as an rl_zoo3-format file (``best_<algo>.yaml``, usable as ``magnav train
--config``) with every trial's results (``trials.csv``) into ``--out``. Needs Ray Tune and Optuna
(``pip install 'magnav-gym[ray]'``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import yaml

from magnav_gym.config import ConfigError, read_yaml, resolve_config_path
from magnav_gym.fileio import atomic_write_text, output_dir
from magnav_gym.params import UserInputError
from magnav_gym.registration import ENV_ID

TYPES = ("loguniform", "uniform", "int", "choice")


def load_space(path: str | Path) -> tuple[dict, dict]:
    """(base hyperparameters mapping {ENV_ID: {...}}, search space) of a tune config, strictly checked."""
    p = resolve_config_path(path)
    if not p.is_file():
        raise FileNotFoundError(f"tune config {str(p)!r} not found")
    raw = read_yaml(p) or {}
    if not isinstance(raw, dict) or set(raw) - {"base", "space"} or "space" not in raw:
        raise ConfigError(f"{p}: keys are 'base' (an rl_zoo3-format file) and 'space', got "
                          f"{sorted(map(str, raw)) if isinstance(raw, dict) else raw!r}")
    base_path = resolve_config_path(raw.get("base") or "configs/agents/ppo.yaml")
    if not base_path.is_file():
        raise FileNotFoundError(f"{p}: base {str(base_path)!r} not found; give an rl_zoo3-format file (e.g. "
                                "configs/agents/ppo.yaml)")
    base = read_yaml(base_path) or {}
    if not isinstance(base, dict) or not isinstance(base.get(ENV_ID), dict):
        raise ConfigError(f"{base_path}: no {ENV_ID!r} mapping of hyperparameters (rl_zoo3 format), the base of {p}")
    space = raw["space"]
    if not isinstance(space, dict) or not space:
        raise ConfigError(f"{p}: space must be a mapping of hyperparameter -> distribution")
    for name, d in space.items():
        if not isinstance(d, dict) or d.get("type") not in TYPES:
            raise ConfigError(f"{p}: space.{name}: a mapping with type one of {TYPES}, got {d!r}")
        keys = {"type", "values"} if d["type"] == "choice" else {"type", "low", "high"}
        if set(d) != keys:
            raise ConfigError(f"{p}: space.{name}: a {d['type']} distribution has the keys {sorted(keys)}, got "
                              f"{sorted(map(str, d))}")
        if d["type"] == "choice":
            if not isinstance(d.get("values"), list) or not d["values"]:
                raise ConfigError(f"{p}: space.{name}: choice needs a non-empty list 'values'")
        else:
            lo, hi = d.get("low"), d.get("high")
            if not (isinstance(lo, (int, float)) and isinstance(hi, (int, float)) and lo < hi) or \
                    (d["type"] == "loguniform" and lo <= 0) or not (math.isfinite(lo) and math.isfinite(hi)):
                raise ConfigError(f"{p}: space.{name}: needs finite numbers low < high (> 0 for loguniform)")
    return base, space


def check_space(algo: str, base: dict, space: dict, path) -> None:
    """Every searched name is a hyperparameter of ``algo`` and the base is a valid recipe for it, checked
    with ``train.load_hyperparams`` before Ray starts (a mistyped name failed every trial inside Ray, and the
    search then ended in ``KeyError: 'score'``)."""
    import difflib

    from .train import load_hyperparams

    load_hyperparams(algo, base)  # the base file's own keys
    probe = {k: (d["values"][0] if d["type"] == "choice" else d["low"]) for k, d in space.items()}
    for name in space:
        try:
            load_hyperparams(algo, {ENV_ID: {**base[ENV_ID], name: probe[name]}})
        except ConfigError as exc:
            if "unknown hyperparameter" not in str(exc):
                raise ConfigError(f"{path}: space.{name}: {exc}") from None
            valid = str(exc).split("valid: ", 1)[-1].split(", ")
            near = difflib.get_close_matches(str(name), valid, n=1)
            raise ConfigError(f"{path}: space.{name}: not a {algo.upper()} hyperparameter"
                              + (f"; did you mean {near[0]!r}?" if near else "") + f" (valid: {', '.join(valid)})") \
                from None


def _tune_space(space: dict) -> dict:
    from ray import tune

    out = {}
    for name, d in space.items():
        t = d["type"]
        out[name] = (tune.loguniform(d["low"], d["high"]) if t == "loguniform" else
                     tune.uniform(d["low"], d["high"]) if t == "uniform" else
                     tune.randint(int(d["low"]), int(d["high"]) + 1) if t == "int" else tune.choice(d["values"]))
    return out


def score(row: dict) -> float:
    """The objective of a training-time evaluation row (``train.CURVE_FIELDS``)."""
    er, nm = float(row["mc_Er"]), float(row["mc_NMax"])
    if not (er > 0 and nm > 0 and math.isfinite(er) and math.isfinite(nm)):
        return 0.0
    return 0.5 * (float(row["mc_mode3_Er"]) / er + float(row["mc_mode3_NMax"]) / nm)


def _trial(config: dict, algo: str, base: dict, timesteps: int, eval_every: int, n_envs: int | None):
    """A Ray Tune function trainable: one training run, reporting the score after every evaluation."""
    import tempfile

    from ray import tune

    from .train import train

    hp = dict(base[ENV_ID])
    for k, v in config.items():
        hp[k] = v.item() if hasattr(v, "item") else v
    with tempfile.TemporaryDirectory(prefix="magnav-tune-") as d:
        train(algo, config={ENV_ID: hp}, out=Path(d) / "run", timesteps=timesteps, eval_every=eval_every,
              checkpoint_every=max(timesteps, 100), n_envs=n_envs, progress=False, quiet=True,
              on_eval=lambda row: tune.report({"score": score(row), "env_steps": row["step"],
                                               "mc_Er": row["mc_Er"], "mc_NMax": row["mc_NMax"]}))


SCHEDULE_KEYS = ("n_steps", "n_envs", "learning_starts", "train_freq")  # what sets when the first update comes


def _check_first_update(algo: str, base: dict, space: dict, eval_every: int, n_envs: int | None) -> None:
    """Every reported score must come after the trial's first update: a score of the untrained policy is the
    same for every trial (same seed, same initial network), so it would rank nothing. Checked for the
    largest values the search space can draw."""
    from .train import first_update

    hp = dict(base.get(ENV_ID) or {})
    for k in SCHEDULE_KEYS:
        d = space.get(k)
        if d is not None:
            hp[k] = max(d["values"]) if d["type"] == "choice" else d["high"]
    first, _, how = first_update(algo, hp, int(n_envs or hp.get("n_envs", 1)))
    if eval_every <= first:
        searched = [k for k in SCHEDULE_KEYS if k in space]
        where = f" at the search space's largest {', '.join(searched)}" if searched else ""
        raise UserInputError(f"--eval-every {eval_every}: a trial would be scored before its first update "
                             f"({how}{where}, so the first update comes after {first} env steps); pass "
                             f"--eval-every above {first} (and --timesteps at least that)")


def tune_hyperparameters(algo: str, *, space: str | Path | None = None, trials: int = 8,
                         timesteps: int = 200_000, eval_every: int = 50_000, grace: int = 2,
                         n_envs: int | None = None, out: str | Path | None = None, address: str | None = None,
                         seed: int = 0, quiet: bool = False) -> Path:
    if algo not in ("ppo", "sac"):
        raise UserInputError(f"--algo {algo!r}: ppo or sac")
    if not 1 <= trials <= 10_000 or not 100 <= eval_every <= timesteps <= 10**10:
        raise UserInputError(f"--trials {trials} (1..10000), --eval-every {eval_every} and --timesteps {timesteps}: "
                             "need 100 <= eval-every <= timesteps")
    space_path = space or f"configs/tune/{algo}.yaml"
    base, sp = load_space(space_path)
    check_space(algo, base, sp, space_path)
    _check_first_update(algo, base, sp, eval_every, n_envs)
    try:
        import ray
        from ray import tune
        from ray.tune.schedulers import ASHAScheduler
        from ray.tune.search.optuna import OptunaSearch
    except ImportError:
        raise UserInputError("magnav tune needs Ray Tune and Optuna: pip install 'magnav-gym[ray]'") from None
    outdir = output_dir(out, f"tune-{algo}", command="tune", offers=(),  # tune has no --overwrite or --resume
                        settings={"algo": algo, "trials": trials, "timesteps": int(timesteps),
                                  "eval_every": int(eval_every), "seed": seed}).resolve()
    from magnav_gym.experiments.execution import RayBackend

    backend = RayBackend(address=address)  # starts or joins Ray (one place for the options)
    try:
        trainable = tune.with_parameters(_trial, algo=algo, base=base, timesteps=int(timesteps),
                                         eval_every=int(eval_every), n_envs=n_envs)
        tuner = tune.Tuner(
            tune.with_resources(trainable, {"cpu": 1}),
            param_space=_tune_space(sp),
            tune_config=tune.TuneConfig(
                metric="score", mode="max", num_samples=int(trials),
                search_alg=OptunaSearch(seed=seed),
                scheduler=ASHAScheduler(time_attr="training_iteration", max_t=max(1, timesteps // eval_every),
                                        grace_period=max(1, grace), reduction_factor=2)),
            run_config=tune.RunConfig(name="tune", storage_path=str(outdir / "ray"), verbose=0 if quiet else 1))
        results = tuner.fit()
        scored = [r for r in results if "score" in (r.metrics or {})]
        if not scored:  # every trial failed before its first evaluation: say why, not KeyError 'score'
            errors = [str(r.error).strip().splitlines()[-1] for r in results if r.error]
            raise RuntimeError(f"magnav tune: none of the {len(results)} trials reported a score"
                               + (f"; the first error: {errors[0]}" if errors else "") + f" (Ray's logs: {outdir}/ray)")
        best = results.get_best_result(metric="score", mode="max")
    finally:
        backend.shutdown()
    rows = []
    for r in results:
        cfg = {k: (v.item() if hasattr(v, "item") else v) for k, v in (r.config or {}).items()}
        m = r.metrics or {}
        rows.append({**cfg, "score": m.get("score"), "env_steps": m.get("env_steps"), "error": str(r.error or "")})
    keys = sorted({k for r in rows for k in r})
    atomic_write_text(outdir / "trials.csv", ",".join(keys) + "\n" + "\n".join(
        ",".join(json.dumps(r.get(k)) for k in keys) for r in rows) + "\n")
    hp = dict(base[ENV_ID])
    hp.update({k: (v.item() if hasattr(v, "item") else v) for k, v in best.config.items()})
    text = (f"# Best of {len(rows)} Ray Tune trials (magnav tune --algo {algo}; score {best.metrics['score']:.4f},\n"
            f"# (Er_mode3/Er + NMax_mode3/NMax)/2 on the Monte Carlo task after {best.metrics['env_steps']:.0f} "
            "env steps). rl_zoo3 format.\n" + yaml.safe_dump({ENV_ID: hp}, sort_keys=False))
    atomic_write_text(outdir / f"best_{algo}.yaml", text)
    if not quiet:
        print(f"best score {best.metrics['score']:.4f}: {best.config}; wrote {outdir}/best_{algo}.yaml, trials.csv")
    del ray
    return outdir
