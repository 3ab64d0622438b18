"""``magnav constrained``: controllers on the constrained task MagNav-LowLoad-v0 at its cost budget.

The task (``configs/tasks/low_load.yaml``) is the Monte Carlo setting with a normal-force limit of 1 uN;
the episode safety cost is the sum of ``info["cost"]`` over the episode, and the budget per episode is
``registration.COST_BUDGETS["MagNav-LowLoad-v0"]``. Every controller runs the same trial seeds (plants,
reference, camera noise) and is scored on tracking (Er, ErMax), load (NMax) and the episode cost, with
the share of episodes within the budget.

"Mode 3 at the same load budget" is mode 3 as the paper tunes it and, to be fair to the scripted
controller, the Figure-9 tuning (N*, K_F) with the lowest mean Er among those whose mean episode cost
is within the budget and that lose no MO, chosen on trial seeds of their own (``TUNE_SEED``), never on
the evaluation seeds. The learned recipes are evaluated seed by seed; Table 2's statistics (Holm,
Cliff's delta) compare each recipe's shipped seed with both mode-3 variants.

Writes ``report.md``, ``report.json``, ``results.csv`` (one row per controller, training seed and trial),
``er_cost.png`` (Er against episode cost, every controller and seed) and, where the runs' folders hold
``lagrangian.csv``, ``cost_curves.png`` (the episode cost and the multiplier during training, per seed).
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np

from ..config import to_dict
from ..metrics import KEYS, fmt
from ..params import UserInputError
from .benchmark import (Controller, Task, _finite, _jsonable, _seed_ci, _sweep_grid, config_root, recipe_seeds,
                        task_env)

ENV_ID = "MagNav-LowLoad-v0"
TASK_CONFIG = "tasks/low_load.yaml"
TUNE_SEED, TUNE_TRIALS = 2025, 20
METRICS = ("Er", "ErMax", "NMax", "cost")


def _task() -> Task:
    from ..config import make_config

    p = config_root() / TASK_CONFIG
    return Task("low_load", "train", make_config(p), p)


def budget() -> float:
    from ..registration import COST_BUDGETS

    return COST_BUDGETS[ENV_ID]


def _check_cost_units(task: Task, controllers: list[Controller]) -> None:
    # info["cost"] is in units of the interface's N_s: comparable only if every controller's N_s is the task's
    for c in controllers:
        itf = c.interface()
        if itf is not None and itf.reward.normal_scale != task.config.reward.normal_scale:
            raise UserInputError(f"{c.label}: trained with reward.normal_scale = {itf.reward.normal_scale} N, the "
                                 f"task's cost is in units of {task.config.reward.normal_scale} N; costs would "
                                 "not compare")


def tune_mode3(task: Task, trials: int = TUNE_TRIALS, backend=None, quick: bool = False) -> dict:
    """The Figure-9 tuning of mode 3 with the lowest mean Er whose mean episode cost is within the budget
    (and no MO lost), on ``trials`` seeds of ``TUNE_SEED``."""
    from ..controllers.modes import Mode3
    from .benchmark import sweep_units
    from .execution import LocalBackend
    from .rollout import trial_seeds
    from .units import rollout_unit

    seeds = trial_seeds(TUNE_SEED, trials)
    ns, kf = _sweep_grid(quick)
    units = sweep_units(task, seeds, quick)
    paper = Mode3(task.config)  # the paper's own tuning (the grid need not contain it)
    d_ns, d_kf = float(np.min(paper.n_star)) / paper.fs, float(paper.k_f)
    units.append({"policy": {"kind": "scripted", "name": "mode3", "kwargs": {"n_star": d_ns, "k_f": d_kf}},
                  "config": to_dict(task.config), "seeds": list(seeds), "sweep_first": len(ns), "tunings": 1,
                  "per_tuning": len(seeds)})
    ns, kf = np.append(ns, d_ns), np.append(kf, d_kf)
    er, cost, lost = np.zeros(len(ns)), np.zeros(len(ns)), np.zeros(len(ns), dtype=bool)
    for u, r in (backend or LocalBackend()).map(rollout_unit, units):
        j, k, m = u["sweep_first"], u["per_tuning"], u["tunings"]
        er[j:j + m] = np.asarray(r["Er"]).reshape(m, k).mean(axis=1)
        cost[j:j + m] = np.asarray(r["cost"]).reshape(m, k).mean(axis=1)
        lost[j:j + m] = np.asarray(r["terminated"]).reshape(m, k).any(axis=1)
    ok = (cost <= budget()) & ~lost & np.isfinite(er)
    if not ok.any():
        raise RuntimeError("no mode-3 tuning of the sweep meets the cost budget")
    best = int(np.flatnonzero(ok)[np.argmin(er[ok])])
    return {"n_star": float(ns[best]), "k_f": float(kf[best]), "tune_Er": float(er[best]),
            "tune_cost": float(cost[best]), "tune_seed": TUNE_SEED, "tune_trials": trials,
            "feasible": int(ok.sum()), "tunings": len(ns), "is_default": best == len(ns) - 1}


def constrained(learned: dict[str, str | Path] | None = None, *, trials: int = 500, seed: int = 7,
                quick: bool = False, out: str | Path | None = None, progress: bool = True, quiet: bool = False,
                backend=None, tune_trials: int | None = None, overwrite: bool = False) -> Path:
    """Modes 1-3, mode 3 tuned to the budget and the learned recipes (default: the shipped ones) on the
    constrained task; see the module docstring. ``overwrite``: write into a non-empty ``out``."""
    from ..fileio import discard_unused_outputs

    with discard_unused_outputs():
        return _constrained(learned, trials, seed, quick, out, progress, quiet, backend, tune_trials, overwrite)


def _constrained(learned, trials, seed, quick, out, progress, quiet, backend, tune_trials, overwrite) -> Path:
    from ..config import versions, write_run_record
    from ..fileio import atomic_write_text, output_dir
    from . import stats as S
    from .benchmark import shipped_recipes
    from .execution import LocalBackend, progress_map
    from .rollout import check_seed, trial_seeds
    from .units import rollout_unit

    t0 = time.perf_counter()
    if not 2 <= trials <= 100_000:
        raise UserInputError(f"trials = {trials}: need 2..100000")
    check_seed(seed)
    task = _task()
    # default: the constrained recipes and, for reference, the general ones (shipped_recipes(None))
    recipes = {k: recipe_seeds(k, v) for k, v in (learned if learned is not None else shipped_recipes(None)).items()}
    learned_cs = [c for cs in recipes.values() for c in cs]
    _check_cost_units(task, learned_cs)
    settings = {"trials": trials, "seed": seed, "quick": bool(quick), "tune_trials": tune_trials,
                "learned": {k: [str(Path(c.path).resolve()) for c in cs] for k, cs in recipes.items()}}
    outdir = output_dir(out, "constrained-quick" if quick else "constrained", overwrite, command="constrained",
                        settings=settings)
    be = backend or LocalBackend()
    tuned = tune_mode3(task, tune_trials or (8 if quick else TUNE_TRIALS), be, quick)
    seeds = trial_seeds(seed, trials)
    entries = [(m, None, {"kind": "scripted", "name": m}, None) for m in ("mode1", "mode2", "mode3")]
    entries.append(("mode3-budget", None, {"kind": "scripted", "name": "mode3",
                                           "kwargs": {"n_star": tuned["n_star"], "k_f": tuned["k_f"]}}, None))
    entries += [(c.label, c, c.spec(), c.interface()) for c in learned_cs]
    units = [{"policy": spec, "config": to_dict(task_env(task.config, itf)), "seeds": seeds, "label": label}
             for label, _, spec, itf in entries]
    res = {u["label"]: r for u, r in progress_map(be, rollout_unit, units, "constrained", progress)}

    d = budget()
    summary = {}
    for label, *_ in entries:
        r = res[label]
        summary[label] = {k: [float(np.nanmean(r[k])), float(np.nanstd(r[k], ddof=1))] for k in METRICS} | {
            "within_budget": float(np.mean(r["cost"] <= d)), "lost": int(np.sum(r["terminated"]))}
    shipped = {name: next((c for c in cs if c.shipped), cs[len(cs) // 2]) for name, cs in recipes.items()}
    groups = {"mode3": "mode3", "mode3-budget": "mode3-budget"} | {n: c.label for n, c in shipped.items()}
    tests = S.comparison_table({k: {g: _finite(res[lab][k]) for g, lab in groups.items()} for k in ("Er", "cost")})
    across = {name: {k: _seed_ci([res[c.label][k] for c in cs], lo=0.0) for k in METRICS}
              | {"within_budget": _seed_ci([np.asarray(res[c.label]["cost"] <= d, float) for c in cs], 0.0, 1.0)}
              for name, cs in recipes.items()}

    lines = ["controller,training_seed,shipped,trial,trial_seed,terminated,cost," + ",".join(KEYS)]
    for label, c, *_ in entries:
        r = res[label]
        name = c.name if c else label
        for i, s in enumerate(seeds):
            lines.append(f"{name},{'' if c is None else c.seed},{int(bool(c and c.shipped))},{i},{s},"
                         f"{int(r['terminated'][i])},{float(r['cost'][i])!r},"
                         + ",".join(repr(float(r[k][i])) for k in KEYS))
    atomic_write_text(outdir / "results.csv", "\n".join(lines) + "\n")
    figs = _figures(outdir, entries, res, recipes, d)
    report = {"env_id": ENV_ID, "task_config": str(task.path), "budget": d, "trials": trials, "seed": seed,
              "quick": quick, "mode3_budget_tuning": tuned, "summary": summary, "tests": tests,
              "across_seeds": across, "shipped": {n: c.label for n, c in shipped.items()}, "figures": figs,
              "wall_seconds": time.perf_counter() - t0, "versions": versions()}
    atomic_write_text(outdir / "report.json", json.dumps(report, indent=2, default=_jsonable))
    md = _report_md(report, entries)
    atomic_write_text(outdir / "report.md", md)
    write_run_record(outdir, task.config, {"trial_seed": seed, "trials": trials, "trial_seeds": seeds},
                     {"learned": {k: [str(c.path) for c in cs] for k, cs in recipes.items()}})
    if not quiet:
        print(md)
        print(f"wrote {outdir}/report.md, report.json, results.csv, {', '.join(figs)}")
    return outdir


def _show(k: str, v: float) -> str:
    return f"{v:.2f}" if k == "cost" else fmt(k, v)


def _report_md(rep: dict, entries) -> str:
    from . import stats as S

    t = rep["mode3_budget_tuning"]
    md = [f"# magnav constrained{' (quick)' if rep['quick'] else ''}: {rep['env_id']}", "",
          f"{rep['trials']} trials (seed {rep['seed']}), the same plants, references and noise for every "
          f"controller. Episode cost budget {rep['budget']:g} (sum of info['cost']: the mean excess of N over "
          "1 uN per step, in uN). `mode3-budget`: the Figure-9 tuning with the lowest Er within the budget "
          f"(N* = {t['n_star'] * 1e6:.3f} uN, K_F = {t['k_f']:.3g}{', the paper tuning' if t['is_default'] else ''}; "
          f"{t['feasible']} of {t['tunings']} tunings (the grid and the paper's) within the budget on "
          f"{t['tune_trials']} tuning trials of seed {t['tune_seed']}).", "",
          "| controller | Er (mm) | ErMax (mm) | NMax (uN) | episode cost | within budget | lost |",
          "|---|---|---|---|---|---|---|"]
    for label, *_ in entries:
        s = rep["summary"][label]
        md.append(f"| {label} | " + " | ".join(f"{_show(k, s[k][0])} ± {_show(k, s[k][1])}"
                                                for k in ("Er", "ErMax", "NMax", "cost"))
                  + f" | {100 * s['within_budget']:.1f} % | {s['lost']} |")
    md += ["", "Er in mm, NMax in uN (mean ± SD over trials).", ""]
    if rep["across_seeds"]:
        md += ["## Across training seeds (mean [95 % CI] of the per-seed means)", "",
               "| recipe | Er (mm) | NMax (uN) | episode cost | within budget |", "|---|---|---|---|---|"]
        for name, a in rep["across_seeds"].items():
            cell = lambda k, f: f"{f(a[k][0])} [{f(a[k][1])}, {f(a[k][2])}]"
            md.append(f"| {name} | {cell('Er', lambda v: fmt('Er', v))} | {cell('NMax', lambda v: fmt('NMax', v))} | "
                      f"{cell('cost', lambda v: f'{v:.2f}')} | {cell('within_budget', lambda v: f'{100 * v:.1f} %')} |")
        md.append("")
    md += ["## Statistics (shipped seed of each recipe against mode 3)", "", S.to_markdown(rep["tests"]), ""]
    md += [f"Figures: {', '.join(rep['figures'])}. Wall time {rep['wall_seconds']:.0f} s."]
    return "\n".join(md) + "\n"


def _figures(outdir: Path, entries, res, recipes, d: float) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..fileio import save_figure

    made = []
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for label, c, *_ in entries:
        r = res[label]
        x, y = float(np.mean(r["cost"])), float(np.nanmean(r["Er"])) * 1e3
        ax.scatter([x], [y], marker="o" if c is None else "^", s=50 if c is None or c.shipped else 25,
                   edgecolors="k" if c is not None and c.shipped else "none")
        ax.annotate(label, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.axvline(d, color="r", ls="--", lw=1, label=f"budget {d:g}")
    ax.set_xscale("symlog", linthresh=0.1)
    ax.set_xlim(left=0.0)  # a cost is >= 0
    ax.set_xlabel("mean episode cost (sum of info['cost'])")
    ax.set_ylabel("Er (mm)")
    ax.set_title("MagNav-LowLoad-v0: Er against episode cost (left of the line: within budget)", fontsize=9)
    ax.legend(fontsize=8)
    save_figure(fig, outdir / "er_cost.png")
    made.append("er_cost.png")
    curves = {name: [(c.seed, c.path.parent / "lagrangian.csv") for c in cs] for name, cs in recipes.items()}
    curves = {k: [(s, f) for s, f in v if f.is_file()] for k, v in curves.items()}
    curves = {k: v for k, v in curves.items() if v}
    if curves:
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        for name, runs in curves.items():
            for s, f in runs:
                rows = list(csv.DictReader(open(f, encoding="utf-8")))
                step = np.array([float(r["step"]) for r in rows])
                jc = np.array([float(r["episode_cost"]) for r in rows])
                lam = np.array([float(r["lambda"]) for r in rows])
                ok = np.isfinite(jc)
                a1.plot(step[ok], jc[ok], lw=0.8, label=f"{name} seed {s}")
                a2.plot(step, lam, lw=0.8)
        a1.axhline(d, color="r", ls="--", lw=1, label="budget")
        a1.set_yscale("symlog", linthresh=1.0)
        a1.set_ylim(bottom=0.0)
        a1.set_ylabel("episode cost (training)")
        a1.legend(fontsize=7)
        a2.set_ylabel("Lagrange multiplier")
        a2.set_xlabel("env steps")
        save_figure(fig, outdir / "cost_curves.png")
        made.append("cost_curves.png")
    return made
