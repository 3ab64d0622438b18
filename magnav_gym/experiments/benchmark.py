"""``magnav benchmark``: every controller on a fixed, documented suite of evaluation tasks.

The suite (``configs/benchmark.yaml``) names tasks, each an env config in ``configs/tasks/`` (plant,
reference, randomisation, sensing) and a declared split: ``train`` (a reference family the shipped learned
controllers train on, evaluated on trial seeds training never uses) or ``test`` (held out: a reference
family or plant/sensing spread that no training config draws; ``check_split`` proves it for a training
config).

A controller brings its interface (action mapping, observation layout, start tilt): the scripted modes
use MagNav-v0's, a learned policy the ``env.yaml`` it was trained with. The task supplies everything else,
so every controller faces the same sampled plants, references and camera noise for the same trial seed
(``rollout.trial_seeds``; the interface does not touch the plant or noise streams).

Results are a tidy table, one row per (controller, training seed, task, trial) with the metrics
(``results.csv``); statistics, normalised scores and figures are functions of that table.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ConfigError, EnvConfig, TerminationParams, from_dict, load_yaml, make_config, to_dict
from ..metrics import KEYS
from ..params import UserInputError
from .rollout import rollout, trial_seeds

SPLITS = ("train", "test")


def config_root() -> Path:
    """The shipped ``configs/`` folder (``magnav_gym.configs``: the repository's folder in an editable
    install, the installed copy otherwise)."""
    from ..config import config_root as root

    return root()


@dataclass(frozen=True)
class TaskSpec:
    config: str = field(metadata={"doc": "env config of the task, relative to the suite file"})
    split: str = field(default="test", metadata={"doc": "'train' or 'test'"})


@dataclass(frozen=True)
class Task:
    name: str
    split: str
    config: EnvConfig
    path: Path


@dataclass(frozen=True)
class Suite:
    seed: int
    trials: int
    tasks: tuple[Task, ...]
    path: Path

    def task(self, name: str) -> Task:
        for t in self.tasks:
            if t.name == name:
                return t
        raise UserInputError(f"unknown task {name!r}; tasks of {self.path}: {[t.name for t in self.tasks]}")


def load_suite(path: str | Path | None = None) -> Suite:
    """The suite file (default: the shipped ``configs/benchmark.yaml``), strictly checked."""
    p = Path(path) if path else config_root() / "benchmark.yaml"
    raw = load_yaml(p)
    unknown = set(raw) - {"seed", "trials", "tasks"}
    if unknown:
        raise ConfigError(f"{p}: unknown key(s) {sorted(unknown)}; valid: seed, trials, tasks")
    seed, trials = raw.get("seed", 7), raw.get("trials", 500)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"{p}: seed = {seed!r}: a non-negative integer")
    if not isinstance(trials, int) or isinstance(trials, bool) or not 2 <= trials <= 100_000:
        raise ConfigError(f"{p}: trials = {trials!r}: an integer in 2..100000")
    tasks = []
    if not isinstance(raw.get("tasks") or {}, dict):
        raise ConfigError(f"{p}: tasks = {raw['tasks']!r}: a mapping of task name -> {{config: <env config>, split: "
                          "train|test}} (as in the shipped configs/benchmark.yaml)")
    for name, spec in (raw.get("tasks") or {}).items():
        if not isinstance(name, str) or not name or "/" in name or "," in name:
            raise ConfigError(f"{p}: task name {name!r}: a non-empty string without '/' or ','")
        ts = from_dict(TaskSpec, spec, f"tasks.{name}")
        if ts.split not in SPLITS:
            raise ConfigError(f"{p}: tasks.{name}.split = {ts.split!r}: must be one of {SPLITS}")
        cfg_path = (p.parent / ts.config).resolve()
        tasks.append(Task(str(name), ts.split, make_config(cfg_path), cfg_path))
    if not tasks:
        raise ConfigError(f"{p}: no tasks")
    return Suite(seed, trials, tuple(tasks), p)


def task_env(task: EnvConfig, interface: EnvConfig | None) -> EnvConfig:
    """The task's plant, reference, randomisation and sensing with a controller's interface (action,
    observation, reward, start tilt). ``interface=None``: MagNav-v0's interface."""
    if interface is None:
        return task
    term = TerminationParams(lost_distance=task.termination.lost_distance,
                             initial_theta=interface.termination.initial_theta)
    # the task's safety limit, so that T_over means the same for every controller
    reward = dataclasses.replace(interface.reward, normal_limit=task.reward.normal_limit)
    return dataclasses.replace(task, action=interface.action, observation=interface.observation,
                               reward=reward, termination=term)


def check_split(suite: Suite, training_config: EnvConfig) -> list[str]:
    """Reasons why a 'test' task is not held out from ``training_config`` ([] if every one is): a test
    task's reference family that training draws, or a fixed test reference that training could draw."""
    problems = []
    tr = training_config.scenario
    train_fams = set(tr.families) if tr.kind == "family" else set()
    for t in suite.tasks:
        if t.split != "test":
            continue
        sc = t.config.scenario
        if sc.kind == "family":
            shared = set(sc.families) & train_fams
            if shared:
                problems.append(f"test task {t.name!r} draws the families {sorted(shared)}, which training draws")
        elif t.config.plant.sensor == training_config.plant.sensor and \
                t.config.randomization == training_config.randomization and sc.kind == tr.kind:
            problems.append(f"test task {t.name!r} has training's reference kind, plant spread and sensing")
    return problems


def run_controller(policy, task: Task, seeds: list[int], *, interface: EnvConfig | None = None,
                   progress: bool = False, desc: str = "") -> dict[str, np.ndarray]:
    """One controller on one task: per-trial metrics (arrays over ``seeds``) and ``terminated``."""
    cfg = task_env(task.config, interface)
    r = rollout(policy, cfg, seeds, progress=progress, desc=desc or task.name)
    out = {k: np.asarray(r.metrics[k], dtype=float) for k in KEYS}
    out["terminated"] = r.terminated.astype(bool)
    return out


def suite_seeds(suite: Suite, trials: int | None = None) -> list[int]:
    return trial_seeds(suite.seed, trials or suite.trials)


# ------------------------------------------------------------------------------------------ controllers
@dataclass(frozen=True)
class Controller:
    """One controller of a benchmark: a scripted mode, the random policy, or one training seed of a
    learned recipe (``path`` = its model.zip; its env.yaml / run.yaml gives the interface)."""

    name: str
    kind: str  # "scripted" | "random" | "learned"
    seed: int | None = None
    path: Path | None = None
    shipped: bool = False  # the recipe's shipped (median) seed

    @property
    def label(self) -> str:
        return self.name if self.seed is None else f"{self.name}/seed{self.seed}"

    def interface(self) -> EnvConfig | None:
        if self.kind != "learned":
            return None
        return learned_interface(self.path)

    def spec(self, rng_seed: int = 0) -> dict:
        """The plain-data description of this controller for a work unit (``units.make_unit_policy``)."""
        if self.kind == "scripted":
            return {"kind": "scripted", "name": self.name}
        if self.kind == "random":
            return {"kind": "random", "seed": int(rng_seed)}
        return {"kind": "learned", "path": str(self.path), "sha1": _sha1(self.path)}

    def make(self, task: Task, rng_seed: int = 0):
        from ..controllers import RandomPolicy, make_policy

        if self.kind == "scripted":
            return make_policy(self.name, task.config)
        if self.kind == "random":
            return RandomPolicy(task.config, seed=rng_seed)
        from magnav_agents.factory import load_agent

        return load_agent(self.path, task_env(task.config, self.interface()))


def _sha1(path: Path) -> str:
    import hashlib

    return hashlib.sha1(Path(path).read_bytes()).hexdigest()


def learned_interface(model_path: Path) -> EnvConfig:
    """The env a learned policy was trained in: ``env.yaml`` beside the model (an env config), else the
    resolved config of its ``run.yaml``."""
    from ..config import read_yaml

    folder = Path(model_path).parent
    if (folder / "env.yaml").is_file():
        return make_config(folder / "env.yaml")
    if (folder / "run.yaml").is_file():
        rec = read_yaml(folder / "run.yaml") or {}  # checked: UTF-8, size, aliases
        if isinstance(rec, dict) and isinstance(rec.get("config"), dict):
            return make_config(rec["config"])
    zoo = folder / Path(model_path).stem / "config.yml"  # an rl_zoo3 run: its hyperparameters' env_kwargs
    if zoo.is_file():
        kw = _zoo_hyperparams(zoo).get("env_kwargs") or {}
        if not isinstance(kw, dict):
            raise ConfigError(f"{zoo}: env_kwargs = {kw!r}: a mapping (config, profile, scenario, overrides)")
        return make_config(kw.get("config"), profile_name=kw.get("profile"), scenario_name=kw.get("scenario"),
                           overrides=kw.get("overrides"))
    if (folder / "run.yaml").is_file():
        raise ConfigError(f"{folder / 'run.yaml'}: holds no 'config' mapping (the env the policy was trained in); copy "
                          "back the run.yaml that `magnav train` wrote beside the model, or put its env.yaml there")
    raise FileNotFoundError(f"{folder}: no env.yaml or run.yaml beside {Path(model_path).name}: the env the "
                            "policy was trained in is unknown; put the env.yaml it was trained with beside it (magnav evaluate "
                            "also takes it as --config)")


def _zoo_hyperparams(path: Path) -> dict:
    """rl_zoo3's ``config.yml`` (an OrderedDict dumped with a Python tag), read safely: that one tag is mapped
    to a plain dict, anything else that would construct Python objects is refused."""
    import yaml

    class _Loader(yaml.SafeLoader):
        pass

    def ordered(loader, node):
        pairs = loader.construct_sequence(node.value[0], deep=True) if node.value else []
        return {k: v for k, v in pairs}

    _Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered)
    from ..config import read_yaml

    data = read_yaml(path, loader=_Loader)  # size, UTF-8 and alias expansion checked; YAML errors named
    return data if isinstance(data, dict) else {}


def recipe_seeds(name: str, spec: str | Path) -> list[Controller]:
    """The training seeds of a learned recipe: a folder with ``recipe.json`` (shipped policies: seeds and
    the shipped one), a folder of ``seed*/model.zip``, a glob of run folders, or one run folder."""
    import glob
    import json
    import re

    p = Path(spec)
    found: list[tuple[int | None, Path]] = []
    shipped_seed = None
    if (p / "recipe.json").is_file():
        try:
            rec = json.loads((p / "recipe.json").read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError) as exc:
            raise ConfigError(f"{p / 'recipe.json'}: not readable JSON ({exc}); restore the recipe.json that "
                              "`magnav_agents.ship` wrote") from None
        seeds_of = rec.get("seeds") if isinstance(rec, dict) else None
        if not (isinstance(seeds_of, list) and seeds_of and all(
                isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds_of)):
            raise ConfigError(f"{p / 'recipe.json'}: 'seeds' must be a non-empty list of training seeds (integers "
                              f">= 0), got {seeds_of!r}; restore the recipe.json that `magnav_agents.ship` wrote")
        shipped_seed = rec.get("shipped_seed")
        for s in seeds_of:
            found.append((int(s), p / "seeds" / f"seed{s}" / "model.zip"))
    else:
        cands = sorted(Path(g) for g in glob.glob(str(spec))) if any(c in str(spec) for c in "*?[") else [p]
        for c in cands:
            if (c / "model.zip").is_file():
                found.append((None, c / "model.zip"))
            elif c.suffix == ".zip" and c.is_file():
                found.append((None, c))
            else:
                found += [(None, m) for m in sorted(c.glob("seed*/model.zip"))]
    if not found:
        raise FileNotFoundError(f"learned recipe {name!r}: no model.zip found at {spec!r}")
    out = []
    for k, (seed, model) in enumerate(found):
        if seed is None:
            m = re.search(r"seed(\d+)", str(model.parent))
            seed = int(m.group(1)) if m else k
        out.append(Controller(name, "learned", seed, model, shipped=seed == shipped_seed))
    return out


def check_learned(controllers, task: Task) -> None:
    """Load every learned controller once (its env record, interface, weights-only network and statistics:
    ``magnav_agents.factory.load_agent``), so a model that cannot run is refused before any work, not after
    the scripted cells. A benchmark never unpickles: a pickled model gets the ways to use it."""
    learned = [c for c in controllers if c.kind == "learned"]
    if not learned:
        return
    from magnav_agents.factory import UnsafeFileError

    for c in learned:
        try:
            c.make(task)
        except UnsafeFileError as exc:
            msg = str(exc)
            if "convert it once" in msg:  # pickled statistics: the conversion makes the model usable here
                raise UnsafeFileError(f"--learned {c.name}: {msg.replace(', or pass --allow-pickle', '')} (a "
                                      "benchmark never unpickles)") from None
            raise UnsafeFileError(
                f"--learned {c.name}: {msg.split('; load it with', 1)[0]}; a benchmark loads weights and JSON "
                "statistics only (it has no pickle option): re-save the model with this project's `magnav train`, "
                f"or score it alone with `magnav evaluate --policy {c.path} --allow-pickle` if you trust the "
                "file") from None


# ------------------------------------------------------------------------------------------ the run
SCRIPTED = ("mode1", "mode2", "mode3", "mode1-paper", "mode2-paper", "mode3-paper")  # both sets, docs/model.md §5.8
GOAL_METRICS = ("Er", "NMax")
TABLE_METRICS = ("Er", "ErMax", "In", "NMax")
# Load measures the start pose does not pin (NMax is often the load at t = 0 with the magnet under the MO at the
# start tilt, which a controller does not choose): the peak from t = 0.5 s and the RMS load (metrics.py).
LOAD_METRICS = ("NMax_late", "N_rms")
GOAL_P, GOAL_DELTA, GOAL_POI = 0.01, 0.5, 0.9


def policies_root() -> Path | None:
    """``agents/policies`` (installed as ``magnav_agents/policies``), or None without the agents package."""
    try:
        import magnav_agents
    except ImportError:
        return None
    return Path(magnav_agents.__file__).parent / "policies"


def shipped_recipes(suite: str | None = "benchmark") -> dict[str, Path]:
    """Learned recipes shipped with multi-seed provenance (``agents/policies/<name>/recipe.json``) for
    ``suite`` (their ``suite`` entry: ``benchmark`` or ``constrained``; None: all)."""
    import json

    root = policies_root()
    if root is None:
        return {}
    out = {}
    for p in sorted(root.glob("*/recipe.json")):
        if suite is None or json.loads(p.read_text()).get("suite", "benchmark") == suite:
            out[p.parent.name] = p.parent
    return out


def _sweep_grid(quick: bool) -> tuple[np.ndarray, np.ndarray]:
    """Mode 3 tunings of the paper's Figure 9: N* in linspace(0.3, 3.0, 25) uN x K_F in logspace(0.05, 5, 12)."""
    import math

    n_star = np.linspace(0.3e-6, 3.0e-6, 5 if quick else 25)
    k_f = np.logspace(math.log10(0.05), math.log10(5.0), 3 if quick else 12)
    ns, kf = (a.ravel() for a in np.meshgrid(n_star, k_f, indexing="ij"))
    return ns, kf


def sweep_units(task: Task, seeds: list[int], quick: bool) -> list[dict]:
    """The Figure-9 tunings of mode 3 on ``seeds`` as rollout units (groups of tunings per batch)."""
    from .rollout import MAX_BATCH

    ns, kf = _sweep_grid(quick)
    k = len(seeds)
    per = max(1, min(len(ns), MAX_BATCH // k, 60))
    cfg = to_dict(task.config)
    return [{"policy": {"kind": "scripted", "name": "mode3",
                        "kwargs": {"n_star": np.repeat(ns[j:j + per], k).tolist(),
                                   "k_f": np.repeat(kf[j:j + per], k).tolist()}},
             "config": cfg, "seeds": list(seeds) * len(ns[j:j + per]), "sweep_first": j, "tunings": len(ns[j:j + per]),
             "per_tuning": k} for j in range(0, len(ns), per)]


def mode3_sweep(task: Task, seeds: list[int], quick: bool = False, progress: bool = False, backend=None
                ) -> dict[str, np.ndarray]:
    """Mean Er and NMax of every Figure-9 tuning of mode 3 over ``seeds``."""
    from .execution import ordered_map
    from .units import rollout_unit

    ns, kf = _sweep_grid(quick)
    units = sweep_units(task, seeds, quick)
    return _sweep_result(ns, kf, list(zip(units, ordered_map(backend, rollout_unit, units))))


def _sweep_result(ns, kf, parts) -> dict[str, np.ndarray]:
    out = {m: np.concatenate([np.asarray(r[m]).reshape(u["tunings"], u["per_tuning"]).mean(axis=1) for u, r in parts])
           for m in ("Er", "NMax")}
    return {"n_star": ns, "k_f": kf, **out}


def benchmark(learned: dict[str, str | Path] | None = None, *, scripted=SCRIPTED, suite: str | Path | None = None,
              tasks: list[str] | None = None, trials: int | None = None, quick: bool = False,
              out: str | Path | None = None, sweep: bool = True, progress: bool = True,
              quiet: bool = False, seed: int | None = None, backend=None, resume: bool = False,
              overwrite: bool = False, _command: str = "benchmark") -> Path:
    """Run every controller on every task of the suite and write the report (see the module docstring).

    learned: recipe name -> a shipped recipe folder, a run folder, or a glob of run folders (one per
    training seed); default: the shipped recipes. ``quick``: 50 trials per task and a coarse sweep.
    ``seed``: root of the trial seeds instead of the suite's (e.g. a validation seed for tuning a recipe,
    keeping the suite's own trials for the reported comparison). ``resume``: continue the run in ``out``
    (the same command, settings and code: ``fileio.output_dir``), reusing its finished cells and sweep
    units; ``overwrite``: write into a non-empty ``out``, replacing the files of the same names."""
    from ..fileio import discard_unused_outputs

    with discard_unused_outputs():
        return _benchmark(learned, scripted, suite, tasks, trials, quick, out, sweep, progress, quiet, seed, backend,
                          resume, overwrite, _command)


def _benchmark(learned, scripted, suite, tasks, trials, quick, out, sweep, progress, quiet, seed, backend, resume,
               overwrite, command) -> Path:
    import json
    import time

    from ..config import versions, write_run_record
    from ..fileio import atomic_write_text, output_dir, save_npz
    from . import stats as S

    t_start = time.perf_counter()
    su = load_suite(suite)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise UserInputError(f"seed = {seed!r}: a non-negative integer (the suite's is {su.seed})")
        su = dataclasses.replace(su, seed=int(seed))
    chosen = [su.task(t) for t in tasks] if tasks else list(su.tasks)
    n = trials or (50 if quick else su.trials)
    if not 2 <= n <= 100_000:
        raise UserInputError(f"trials = {n}: need 2..100000")
    seeds = suite_seeds(su, n)
    recipes = {k: recipe_seeds(k, v) for k, v in (learned if learned is not None else shipped_recipes()).items()}
    controllers = [Controller(m, "scripted") for m in scripted] + [Controller("random", "random")]
    for seeds_of in recipes.values():
        controllers += seeds_of
    settings = {"suite": str(su.path.resolve()), "seed": su.seed, "trials": n, "quick": bool(quick),
                "tasks": [t.name for t in chosen], "scripted": list(scripted), "sweep": bool(sweep),
                "learned": {k: [str(Path(c.path).resolve()) for c in cs] for k, cs in recipes.items()}}
    if resume and out is None:
        raise FileNotFoundError("--resume needs the --out folder of the run to continue")
    offers = ("--overwrite", "--resume") if command == "benchmark" else ("--overwrite",)
    outdir = output_dir(out, "benchmark-quick" if quick else "benchmark", overwrite, command=command,
                        settings=settings, resume=resume, offers=offers)  # checked before any work
    check_learned(controllers, chosen[0])  # every model loads before any cell runs (a refusal releases the folder)

    from .execution import progress_map
    from .results import ResultsDir
    from .units import rollout_unit

    rd = ResultsDir(outdir)
    results: dict[str, dict[str, dict[str, np.ndarray]]] = {t.name: {} for t in chosen}  # task -> label -> metrics
    sweeps: dict[str, dict[str, np.ndarray]] = {}
    units, sweep_parts = [], {}
    for task in chosen:
        for c in controllers:
            name = f"data/{task.name}/{c.label.replace('/', '__')}.npz"
            spec = c.spec(su.seed)
            meta = {"stage": "benchmark", "task": task.name, "task_config": to_dict(task.config), "controller": c.label,
                    "policy": spec, "seed": su.seed, "trials": n}
            data = rd.load_valid(name, meta, seeds) if resume else None
            if data is not None:
                results[task.name][c.label] = data
                continue
            units.append({"policy": spec, "config": to_dict(task_env(task.config, c.interface())), "seeds": seeds,
                          "name": name, "meta": meta, "key": (task.name, c.label)})
        if sweep:
            sweep_parts[task.name] = []
            for u in sweep_units(task, seeds[: (5 if quick else 20)], quick):
                name = f"data/{task.name}/__sweep__{u['sweep_first']:04d}.npz"
                meta = {"stage": "benchmark-sweep", "task": task.name, "task_config": to_dict(task.config),
                        "unit": {k: u[k] for k in ("policy", "seeds")}}
                data = rd.load_valid(name, meta) if resume else None
                if data is not None:
                    sweep_parts[task.name].append((u, data))
                    continue
                units.append(dict(u, key=(task.name, "__sweep__", u["sweep_first"]), name=name, meta=meta))
    for unit, res in progress_map(backend, rollout_unit, units, "benchmark units", progress):
        key = unit["key"]
        if key[1] == "__sweep__":
            rd.save_npz(unit["name"], unit["meta"], **{k: res[k] for k in ("Er", "NMax")})
            sweep_parts[key[0]].append((unit, res))
        else:
            rd.save_npz(unit["name"], unit["meta"], **{k: res[k] for k in KEYS + ("terminated", "seeds")})  # arrays only
            results[key[0]][key[1]] = {k: res[k] for k in KEYS + ("terminated",)}
    for tname, parts in sweep_parts.items():
        ns, kf = _sweep_grid(quick)
        sweeps[tname] = _sweep_result(ns, kf, sorted(parts, key=lambda ur: ur[0]["sweep_first"]))
        save_npz(outdir / "data" / f"{tname}_sweep.npz", **sweeps[tname])

    # ---- tidy table
    lines = ["controller,training_seed,shipped,task,split,trial,trial_seed,terminated," + ",".join(KEYS)]
    for task in chosen:
        for c in controllers:
            m = results[task.name][c.label]
            for i, s in enumerate(seeds):
                vals = ",".join(repr(float(m[k][i])) for k in KEYS)
                lines.append(f"{c.name},{'' if c.seed is None else c.seed},{int(c.shipped)},{task.name},{task.split},"
                             f"{i},{s},{int(m['terminated'][i])},{vals}")
    atomic_write_text(outdir / "results.csv", "\n".join(lines) + "\n")

    # ---- statistics per task: Table 2's tests over the scripted modes and each recipe's shipped seed
    shipped = {name: next((c for c in cs if c.shipped), cs[len(cs) // 2]) for name, cs in recipes.items()}
    per_task, goals = {}, []
    for task in chosen:
        res = results[task.name]
        groups = {m: m for m in scripted} | {name: c.label for name, c in shipped.items()}
        tests = S.comparison_table({k: {g: _finite(res[lab][k]) for g, lab in groups.items()}
                                    for k in TABLE_METRICS})
        summary = {g: {k: _mean_sd(res[lab][k]) for k in TABLE_METRICS + LOAD_METRICS}
                   | {"lost": int(res[lab]["terminated"].sum())} for g, lab in groups.items()}
        across = {name: {k: _seed_ci([res[c.label][k] for c in cs]) for k in TABLE_METRICS + LOAD_METRICS}
                  for name, cs in recipes.items()}
        per_task[task.name] = {"split": task.split, "summary": summary, "tests": tests, "across_seeds": across}
        for name in shipped:
            if "mode3" not in groups:
                continue
            row = {"recipe": name, "task": task.name, "lost": summary[name]["lost"]}
            ok = row["lost"] == 0
            for k in GOAL_METRICS:
                pair = _pair(tests, k, "mode3", name)
                delta = pair["cliffs_delta"] if pair["a"] == "mode3" else -pair["cliffs_delta"]  # > 0: learned lower
                row[k] = {"p_holm": pair["p_holm"], "delta": delta}
                ok = ok and pair["p_holm"] < GOAL_P and delta >= GOAL_DELTA
            row["met"] = bool(ok)
            goals.append(row)

    # ---- aggregates across seeds and tasks (random = 0, mode 3 = 100)
    from .aggregate import iqm, normalized_score, probability_of_improvement, stratified_bootstrap_ci

    agg = {}
    for name, cs in recipes.items():
        agg[name] = {}
        for k in GOAL_METRICS:
            sc = np.array([[np.nanmean(normalized_score(results[t.name][c.label][k],
                                                        np.nanmean(results[t.name]["random"][k]),
                                                        np.nanmean(results[t.name]["mode3"][k])))
                            for t in chosen] for c in cs])
            est, lo, hi = stratified_bootstrap_ci(sc, iqm, reps=2000, seed=su.seed)
            poi = probability_of_improvement([[_finite(results[t.name][c.label][k]) for t in chosen] for c in cs],
                                             [_finite(results[t.name]["mode3"][k]) for t in chosen],
                                             reps=2000, seed=su.seed)
            agg[name][k] = {"iqm": est, "iqm_ci": [lo, hi], "poi": poi[0], "poi_ci": [poi[1], poi[2]],
                            "scores": sc.tolist()}
    # ---- figures
    figs = _figures(outdir, chosen, results, sweeps, recipes, scripted)
    report = {"suite": str(su.path), "trials": n, "seed": su.seed, "quick": quick,
              "tasks": {t.name: {"split": t.split, "config": str(t.path)} for t in chosen},
              "controllers": [c.label for c in controllers], "per_task": per_task, "goals": goals,
              "aggregate": agg, "figures": figs, "wall_seconds": time.perf_counter() - t_start,
              "versions": versions()}
    atomic_write_text(outdir / "report.json", json.dumps(report, indent=2, default=_jsonable))
    md = _report_md(report, chosen, recipes)
    atomic_write_text(outdir / "report.md", md)
    write_run_record(outdir, chosen[0].config, {"suite_seed": su.seed, "trials": n, "trial_seeds": seeds},
                     {"suite": str(su.path), "tasks": [t.name for t in chosen],
                      "learned": {k: [str(c.path) for c in cs] for k, cs in recipes.items()}})
    if not quiet:
        print(md)
        print(f"wrote {outdir}/report.md, report.json, results.csv, {', '.join(figs)}")
    return outdir


def _finite(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v[np.isfinite(v)]


def _mean_sd(v) -> list[float]:
    f = _finite(v)
    return [float(f.mean()), float(f.std(ddof=1)) if f.size > 1 else 0.0]


def _seed_ci(per_seed_values, lo: float = -np.inf, hi: float = np.inf) -> list[float]:
    """Mean [95 % CI] of the per-seed means, the CI clipped to the quantity's range [lo, hi] (with few
    seeds a t interval can leave it: a cost below 0, a share above 1)."""
    from .aggregate import mean_ci

    m, a, b = mean_ci([float(np.nanmean(v)) for v in per_seed_values])
    return [float(m), float(max(a, lo)), float(min(b, hi))]


def _pair(tests: list[dict], metric: str, a: str, b: str) -> dict:
    t = next(t for t in tests if t["metric"] == metric)
    return next(p for p in t["pairs"] if {p["a"], p["b"]} == {a, b})


def _jsonable(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


CURVE_TAGS = (("eval/Er", "Er (mm), training-time evaluation", 1e3), ("eval/NMax", "NMax (uN)", 1e6),
              ("rollout/ep_rew_mean", "episode return", 1.0))


def learning_curve(model_path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """tag -> (steps, values) of a training run: ``curve.csv`` beside the model, else its TensorBoard logs."""
    folder = Path(model_path).parent
    csv = folder / "curve.csv"
    if csv.is_file():
        data = np.genfromtxt(csv, delimiter=",", names=True, dtype=float)
        out = {}
        for tag, _, _ in CURVE_TAGS:
            col = tag.replace("/", "_")
            if col in data.dtype.names:
                ok = np.isfinite(data[col])
                out[tag] = (data["step"][ok], data[col][ok])
        return out
    try:
        from magnav_agents.curves import read_scalars
    except ImportError:
        return {}
    try:
        sc = read_scalars(folder)
    except Exception:  # noqa: BLE001 - no or unreadable logs: no curve
        return {}
    return {tag: (np.array([s for s, _ in sc[tag]], float), np.array([v for _, v in sc[tag]], float))
            for tag, _, _ in CURVE_TAGS if tag in sc}


def _figures(outdir: Path, tasks, results, sweeps, recipes, scripted) -> list[str]:
    import math

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..fileio import save_figure

    made = []
    cols = min(4, len(tasks))
    rows = math.ceil(len(tasks) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    marks = {"mode1": "s", "mode2": "^", "mode3": "*"}  # the paper presets: the same shapes, open
    for ax, task in zip(axes.ravel(), tasks):
        res = results[task.name]
        if task.name in sweeps:
            sw = sweeps[task.name]
            ax.scatter(sw["Er"] * 1e3, sw["NMax"] * 1e6, s=6, c="0.75", label="mode 3 tunings (Fig. 9)")
        for m in scripted:
            paper = m.endswith("-paper")
            ax.scatter(np.nanmean(res[m]["Er"]) * 1e3, np.nanmean(res[m]["NMax"]) * 1e6,
                       marker=marks.get(m.removesuffix("-paper"), "o"), s=90 if m == "mode3" else 50,
                       c="none" if paper else "k", edgecolors="k", label=m, zorder=3)
        for j, (name, cs) in enumerate(recipes.items()):
            er = [np.nanmean(res[c.label]["Er"]) * 1e3 for c in cs]
            nm = [np.nanmean(res[c.label]["NMax"]) * 1e6 for c in cs]
            edge = ["k" if c.shipped else "none" for c in cs]
            ax.scatter(er, nm, s=36, c=colors[j % len(colors)], edgecolors=edge, label=f"{name} (seeds)", zorder=4)
        ax.set_title(f"{task.name} ({task.split})", fontsize=10)
        ax.set_xscale("log")
        ax.set_xlabel("Er (mm)")
        ax.set_ylabel("NMax (uN)")
        lo = min(np.nanmean(res[m]["NMax"]) for m in res if m != "random") * 1e6
        ax.set_ylim(max(0.0, lo - 0.3), min(3.2, lo + 2.0))
    for ax in axes.ravel()[len(tasks):]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7, loc="upper right")
    fig.suptitle("Er-NMax plane per task: lower left is better (black edge: the shipped seed)")
    fig.tight_layout()
    save_figure(fig, outdir / "er_nmax.png")
    made.append("er_nmax.png")

    curves = {name: [learning_curve(c.path) for c in cs] for name, cs in recipes.items()}
    if any(any(cv) for cvs in curves.values() for cv in cvs):
        fig, axes = plt.subplots(1, len(CURVE_TAGS), figsize=(5 * len(CURVE_TAGS), 3.6))
        for ax, (tag, label, f) in zip(axes, CURVE_TAGS):
            for j, (name, cvs) in enumerate(curves.items()):
                runs = [cv[tag] for cv in cvs if tag in cv and len(cv[tag][0])]
                if not runs:
                    continue
                grid = np.unique(np.concatenate([r[0] for r in runs]))
                vals = np.array([np.interp(grid, s, v, left=np.nan, right=np.nan) for s, v in runs]) * f
                c = colors[j % len(colors)]
                ax.plot(grid, np.nanmedian(vals, axis=0), color=c, label=f"{name}: median of {len(runs)} seeds")
                ax.fill_between(grid, np.nanmin(vals, axis=0), np.nanmax(vals, axis=0), color=c, alpha=0.2)
            ax.set_xlabel("env steps")
            ax.set_ylabel(label)
        axes[0].legend(fontsize=8)
        fig.suptitle("Learning curves across training seeds (band: min-max)")
        fig.tight_layout()
        save_figure(fig, outdir / "learning_curves.png")
        made.append("learning_curves.png")
    return made


def _report_md(report: dict, tasks, recipes) -> str:
    from ..metrics import DISPLAY, fmt

    md = [f"# magnav benchmark{' (quick)' if report['quick'] else ''}", "",
          f"{report['trials']} trials per task, seed {report['seed']} (suite {report['suite']}); every controller "
          "on the same sampled plants, references and camera noise. Learned recipes: "
          + (", ".join(f"{k} ({len(v)} training seeds)" for k, v in recipes.items()) or "none") + ".", "",
          "## Tasks", "", "| task | split | config |", "|---|---|---|"]
    md += [f"| {t.name} | {t.split} | {Path(report['tasks'][t.name]['config']).name} |" for t in tasks]
    md += ["", "## Summary", "", summary_table(report)]
    if report["goals"]:
        md += ["", f"## Goal: the shipped seed beats mode 3 on Er and NMax (Holm p < {GOAL_P}, Cliff's delta >= "
               f"{GOAL_DELTA}, no MO lost)", "", "| recipe | task | Er p_holm | Er delta | NMax p_holm | NMax delta | "
               "lost | met |", "|---|---|---|---|---|---|---|---|"]
        for g in report["goals"]:
            md.append(f"| {g['recipe']} | {g['task']} | {g['Er']['p_holm']:.1e} | {g['Er']['delta']:+.2f} | "
                      f"{g['NMax']['p_holm']:.1e} | {g['NMax']['delta']:+.2f} | {g['lost']} | "
                      f"{'yes' if g['met'] else '**no**'} |")
    if report["aggregate"]:
        md += ["", "## Aggregate over tasks and training seeds (random policy = 0, mode 3 = 100)", "",
               "| recipe | metric | IQM of normalised score [95 % CI] | P(improvement over mode 3) [95 % CI] |",
               "|---|---|---|---|"]
        for name, a in report["aggregate"].items():
            for k, v in a.items():
                md.append(f"| {name} | {k} | {v['iqm']:.1f} [{v['iqm_ci'][0]:.1f}, {v['iqm_ci'][1]:.1f}] | "
                          f"{v['poi']:.3f} [{v['poi_ci'][0]:.3f}, {v['poi_ci'][1]:.3f}] |")
    for t in tasks:
        pt = report["per_task"][t.name]
        cols = TABLE_METRICS + LOAD_METRICS
        md += ["", f"## {t.name} ({t.split})", "", "| controller | " + " | ".join(
            f"{k} ({DISPLAY[k][1]})" for k in cols) + " | lost |", "|---" * (len(cols) + 2) + "|"]
        for g, s in pt["summary"].items():
            md.append(f"| {g} | " + " | ".join(f"{fmt(k, s[k][0])} ± {fmt(k, s[k][1])}" for k in cols)
                      + f" | {s['lost']} |")
        for name, a in pt["across_seeds"].items():
            md.append(f"| {name}, mean of seeds [95 % CI] | " + " | ".join(
                f"{fmt(k, a[k][0])} [{fmt(k, a[k][1])}, {fmt(k, a[k][2])}]" for k in cols) + " | |")
        md += ["", "NMax_late: the peak load over frames from t = 0.5 s; N_rms: the RMS load. Neither is pinned by "
               "the start pose, which often sets NMax (the load at t = 0 at the start tilt)."]
        from .stats import to_markdown

        md += ["", to_markdown(pt["tests"])]
    return "\n".join(md) + "\n"


def summary_table(report: dict) -> str:
    """A compact Markdown table of a benchmark report: per task, mean Er / NMax / NMax_late / N_rms of the
    scripted modes and of each recipe's shipped seed, and whether the goal against mode 3 is met."""
    from ..metrics import fmt

    goals = {(g["recipe"], g["task"]): g["met"] for g in report.get("goals", [])}
    first = next(iter(report["per_task"].values()))
    groups = list(first["summary"])
    shown = ("Er", "NMax") + LOAD_METRICS
    head = "| task | split | " + " | ".join(f"{g} {' / '.join(shown)}" for g in groups) + " | goal met |"
    lines = [head, "|---" * (len(groups) + 3) + "|"]
    for task, pt in report["per_task"].items():
        cells = [" / ".join(fmt(k, pt["summary"][g][k][0]) for k in shown) for g in groups]
        met = ", ".join(f"{r}: {'yes' if ok else 'no'}" for (r, t), ok in goals.items() if t == task) or "-"
        lines.append(f"| {task} | {pt['split']} | " + " | ".join(cells) + f" | {met} |")
    lines.append("")
    lines.append("Er in mm, NMax, NMax_late (the peak from t = 0.5 s) and N_rms in uN (means over trials); goal: Holm "
                 "p < 0.01 and Cliff's delta >= 0.5 against mode 3 on Er and NMax, no MO lost.")
    return "\n".join(lines)
