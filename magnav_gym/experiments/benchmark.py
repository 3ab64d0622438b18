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

from ..config import ConfigError, EnvConfig, TerminationParams, from_dict, load_yaml, make_config
from ..metrics import KEYS
from .rollout import rollout, trial_seeds

SPLITS = ("train", "test")


def config_root() -> Path:
    """The ``configs/`` folder shipped with the package (a repository checkout or the installed copy)."""
    here = Path(__file__).resolve().parent
    for cand in (here.parent / "configs", here.parent.parent / "configs"):
        if (cand / "benchmark.yaml").is_file():
            return cand
    raise FileNotFoundError("configs/benchmark.yaml not found beside the package; reinstall magnav-gym")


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
        raise ValueError(f"unknown task {name!r}; tasks of {self.path}: {[t.name for t in self.tasks]}")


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
    for name, spec in (raw.get("tasks") or {}).items():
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

    def make(self, task: Task, rng_seed: int = 0):
        from ..controllers import RandomPolicy, make_policy

        if self.kind == "scripted":
            return make_policy(self.name, task.config)
        if self.kind == "random":
            return RandomPolicy(task.config, seed=rng_seed)
        from magnav_agents.factory import load_agent

        return load_agent(self.path)


def learned_interface(model_path: Path) -> EnvConfig:
    """The env a learned policy was trained in: ``env.yaml`` beside the model (an env config), else the
    resolved config of its ``run.yaml``."""
    import yaml

    folder = Path(model_path).parent
    if (folder / "env.yaml").is_file():
        return make_config(folder / "env.yaml")
    if (folder / "run.yaml").is_file():
        rec = yaml.safe_load((folder / "run.yaml").read_text()) or {}
        if isinstance(rec.get("config"), dict):
            return make_config(rec["config"])
    raise FileNotFoundError(f"{folder}: no env.yaml or run.yaml beside {Path(model_path).name}: the env the "
                            "policy was trained in is unknown")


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
        rec = json.loads((p / "recipe.json").read_text())
        shipped_seed = rec.get("shipped_seed")
        for s in rec["seeds"]:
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
