"""``magnav reproduce``: the paper's tables and figures regenerated side by side with its printed values.

Stages (each writes its data before its tables, every file atomically, each work unit as it finishes;
``--resume`` keeps every finished unit that is valid for these settings and this code, in every stage):

1. Table 4 / Figures 6, 7b -- nominal plant, the Sec. 3 simulation setting (A = -30 mm, omega = 1.26
   rad/s), one run per mode. Horizon 12 s: Table 4's In values imply runs of >= 110 s for mode 1 and
   >= 250 s for mode 3, which no single horizon reconciles (docs/model.md C3); we compare NMax and N_rms and
   list In only for completeness.
2. Table 5 / Figure 8 -- Monte Carlo, 500 trials per mode, seed 7, the env's Table 1 perturbations
   (sigma 0.1 on mu_F, k_frD, drive coupling) plus k_r0 (C21b), camera noise. Chunks of trials are
   stored as they finish, so an interrupted run loses at most one chunk.
3. Table 2 -- Kruskal-Wallis, pairwise Mann-Whitney U with Holm, Cliff's delta, per metric.
4. Figure 9 -- Pareto sweep of mode 3: N* in linspace(0.3, 3.0, 25) uN x K_F in logspace(0.05, 5, 12),
   nominal plant, one run per tuning; non-dominated (Er, NMax) set; Spearman correlations.
5. Table 6 / Figure 10 -- the same Monte Carlo trials with the shear-thinning drag surrogate.

One parameter set and one set of controller gains for everything; nothing is tuned per table.

``--controllers`` picks the controller set the stages run (docs/model.md §5.8): ``ours`` (the default: mode1,
mode2, mode3, the project's improved baselines; files and report as before the option existed), ``paper``
(mode1-paper, mode2-paper, mode3-paper, the controllers as the paper's text describes them; their stage data
and figures under ``paper/``) or ``both`` (each set's stages, tables, claim checks and figures, side by side).
With ``paper`` or ``both``, report.json is ``{"controllers", "controller_sets": {set: <the keys a one-set
report has>}, "goal": {set: {"checks", "conflict"}}}`` and the report states issue 22's goal for each set:
Table 5 Er, ErMax and NMax within 15 % of the paper, its four orderings, Table 2 significant after Holm,
Table 6 below 1 %, and Table 4 within 15 % or the measured conflict between the two tables.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..config import make_config, to_dict, versions, write_run_record
from ..fileio import save_figure
from ..metrics import DISPLAY, KEYS, fmt
from ..params import UserInputError
from . import stats as S
from .execution import progress_map
from .results import ResultsDir
from .rollout import trial_seeds

MODES = ("mode1", "mode2", "mode3")
CONTROLLER_SETS = {"ours": MODES, "paper": ("mode1-paper", "mode2-paper", "mode3-paper")}  # docs/model.md §5.8
CONTROLLER_CHOICES = ("ours", "paper", "both")
SET_PREFIX = {"ours": "", "paper": "paper/"}  # where a set's stage data and figures live in the run folder
PAPER_SEED = 7  # the Monte Carlo seed of the paper's Sec. 4.1 (Tables 5, 2, 6)
GOAL_TOL = 0.15  # issue 22's goal: within 15 % of the paper's figure
METRICS4 = ("Er", "ErMax", "In", "NMax")
UNIT = DISPLAY

# The paper's printed values (Guerra et al. 2026), in SI. None where the value did not survive.
PAPER_TABLE4 = {  # Sec. 3 simulation, Table 4 (docs/model.md C3, C4)
    "mode1": {"Er": 4.8e-3, "ErMax": None, "In": 4.4e-10, "NMax": 2.0e-6},
    "mode2": {"Er": None, "ErMax": None, "In": 3.7e-10, "NMax": 1.9e-6},
    "mode3": {"Er": None, "ErMax": None, "In": 1.6e-10, "NMax": 0.8e-6},
}
PAPER_TABLE5 = {  # Monte Carlo means (docs/model.md §3.5)
    "mode1": {"Er": 5.81e-3, "ErMax": 11.96e-3, "In": 6.237e-11, "NMax": 2.279e-6},
    "mode2": {"Er": 5.61e-3, "ErMax": 10.86e-3, "In": 4.332e-11, "NMax": 1.900e-6},
    "mode3": {"Er": 5.53e-3, "ErMax": 10.57e-3, "In": 1.043e-11, "NMax": 1.233e-6},
}
# Table 4 as the paper prints it (its Table 4 and Sec. 3: Er 4.8 / 3.3 / 2.1 mm, ErMax 14.6 / 8.8 / 8.0 mm); the
# `ours` report keeps PAPER_TABLE4, so it is unchanged; the paper set and the goal use these.
PAPER_TABLE4_PRINTED = {m: {**PAPER_TABLE4[m], **v} for m, v in {
    "mode1": {"ErMax": 14.6e-3}, "mode2": {"Er": 3.3e-3, "ErMax": 8.8e-3},
    "mode3": {"Er": 2.1e-3, "ErMax": 8.0e-3}}.items()}
PAPER_TABLE6_CHANGE = 0.01  # "maximum absolute variation ... below" (the value is lost; the issue reads 1 %)


_fmt = fmt


def _base(mode: str) -> str:
    """The paper's mode a controller stands for (its row of the paper's tables)."""
    return mode.removesuffix("-paper")


def controller_sets(controllers: str) -> tuple[str, ...]:
    if controllers not in CONTROLLER_CHOICES:
        raise UserInputError(f"--controllers {controllers!r}: choose one of {', '.join(CONTROLLER_CHOICES)}")
    return ("ours", "paper") if controllers == "both" else (controllers,)


def _rel(ours: float, paper: float | None) -> str:
    return "n/a" if paper is None else f"{(ours / paper - 1) * 100:+.1f} %"


# ------------------------------------------------------------------------------------------ stages
def _monte_carlo(run: ResultsDir, tag: str, overrides: dict, n: int, seed: int, chunk: int, progress: bool,
                 stop_after: int | None, backend, modes=MODES) -> dict[str, dict[str, np.ndarray]]:
    """Per mode: metrics arrays over n trials, from chunk files; missing or invalid chunks are computed as
    units on ``backend`` (each a batch of trials) and saved by this process as they finish."""
    from .units import rollout_unit

    cfg = to_dict(make_config(overrides=overrides))
    seeds = trial_seeds(seed, n)
    parts: dict[tuple[str, int], dict] = {}
    todo = []
    for mode in modes:
        for c0 in range(0, n, chunk):
            name = f"{tag}/{mode}_{c0:04d}.npz"
            meta = {"stage": tag, "mode": mode, "overrides": overrides, "seed": seed, "first": c0}
            data = run.load_valid(name, meta, seeds[c0:c0 + chunk])
            if data is None:
                todo.append({"policy": {"kind": "scripted", "name": mode}, "config": cfg,
                             "seeds": seeds[c0:c0 + chunk], "name": name, "meta": meta, "key": (mode, c0)})
            else:
                parts[(mode, c0)] = data
    for done, (unit, res) in enumerate(progress_map(backend, rollout_unit, todo, f"{tag} chunks", progress), 1):
        run.save_npz(unit["name"], unit["meta"], seeds=res["seeds"], terminated=res["terminated"],
                     **{k: res[k] for k in KEYS})
        parts[unit["key"]] = {k: res[k] for k in KEYS + ("seeds", "terminated")}
        if stop_after is not None and done >= stop_after and done < len(todo):
            raise KeyboardInterrupt(f"stopped after {stop_after} chunk(s) (test hook)")
    out: dict[str, dict[str, np.ndarray]] = {}
    for mode in modes:
        ps = [parts[(mode, c0)] for c0 in range(0, n, chunk)]
        out[mode] = {k: np.concatenate([p[k] for p in ps]) for k in KEYS + ("seeds", "terminated")}
    return out


def _table4(run: ResultsDir, progress: bool, backend, modes=MODES, prefix: str = "") -> dict:
    from .units import rollout_unit

    overrides = {"scenario": "sim", "randomization.enabled": False}
    cfg = make_config(scenario_name="sim", overrides={"randomization.enabled": False})
    res, traces = {}, {}
    meta = {"stage": "table4", "overrides": overrides}
    z = run.load_valid(f"{prefix}table4/data.npz", meta)
    if z is not None:
        for mode in modes:
            res[mode] = {k: float(z[f"{mode}_{k}"]) for k in KEYS}
            traces[mode] = {k.split("__")[1]: z[k] for k in z if k.startswith(f"{mode}__")}
        return {"metrics": res, "traces": traces, "overrides": overrides}
    units = []
    for m in modes:  # each mode's run is kept as it finishes (an interrupted stage resumes where it was)
        z = run.load_valid(f"{prefix}table4/{m}.npz", {**meta, "mode": m})
        if z is None:
            units.append({"policy": {"kind": "scripted", "name": m}, "config": to_dict(cfg),
                          "seeds": trial_seeds(7, 1), "record": True, "mode": m})
        else:
            res[m] = {k: float(z[k]) for k in KEYS}
            traces[m] = {k[2:]: z[k] for k in z if k.startswith("__")}
    arrays = {}
    for unit, r in progress_map(backend, rollout_unit, units, "table4", progress):
        mode = unit["mode"]
        res[mode] = {k: float(r[k][0]) for k in KEYS}
        traces[mode] = {k: v[:, 0] for k, v in r["traces"].items()}
        run.save_npz(f"{prefix}table4/{mode}.npz", {**meta, "mode": mode},
                     **{k: np.array(v) for k, v in res[mode].items()},
                     **{f"__{k}": v for k, v in traces[mode].items()})
    for mode in modes:
        arrays.update({f"{mode}_{k}": np.array(v) for k, v in res[mode].items()})
        arrays.update({f"{mode}__{k}": v for k, v in traces[mode].items()})
    run.save_npz(f"{prefix}table4/data.npz", meta, **arrays)
    return {"metrics": res, "traces": traces, "overrides": overrides}


def _pareto(run: ResultsDir, quick: bool, progress: bool, backend, mode3: str = "mode3", prefix: str = "") -> dict:
    from .units import rollout_unit

    meta = {"stage": f"{prefix}pareto", "quick": quick}
    data = run.load_valid(f"{prefix}pareto/data.npz", meta)
    if data is not None:
        return data
    n_star = np.linspace(0.3e-6, 3.0e-6, 5 if quick else 25)
    k_f = np.logspace(math.log10(0.05), math.log10(5.0), 3 if quick else 12)
    ns, kf = (a.ravel() for a in np.meshgrid(n_star, k_f, indexing="ij"))
    cfg = to_dict(make_config(overrides={"randomization.enabled": False}))
    seed = trial_seeds(7, 1)[0]
    per = 60  # tunings per unit
    units = [{"policy": {"kind": "scripted", "name": mode3,
                         "kwargs": {"n_star": ns[j:j + per].tolist(), "k_f": kf[j:j + per].tolist()}},
              "config": cfg, "seeds": [seed] * len(ns[j:j + per]), "first": j} for j in range(0, len(ns), per)]
    got, todo = {}, []
    for u in units:  # each unit's result is kept as it finishes, so an interrupted sweep resumes where it was
        name = f"{prefix}pareto/unit_{u['first']:04d}.npz"
        umeta = {**meta, "unit": {k: u[k] for k in ("policy", "seeds", "first")}}
        part = run.load_valid(name, umeta)
        if part is None:
            todo.append(dict(u, name=name, meta=umeta))
        else:
            got[u["first"]] = part
    for u, r in progress_map(backend, rollout_unit, todo, "pareto", progress):
        run.save_npz(u["name"], u["meta"], **{k: r[k] for k in KEYS})
        got[u["first"]] = r
    data = {"n_star": ns, "k_f": kf, **{k: np.concatenate([got[u["first"]][k] for u in units]) for k in KEYS}}
    run.save_npz(f"{prefix}pareto/data.npz", meta, **data)
    return data


def pareto_front(er: np.ndarray, nmax: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated points (lower Er and lower NMax are better), sorted by Er."""
    order = np.lexsort((nmax, er))
    front, best_n = [], np.inf
    for i in order:
        if nmax[i] < best_n:
            front.append(i)
            best_n = nmax[i]
    return np.array(front, dtype=int)


# ------------------------------------------------------------------------------------------ tables
def _table_md(title: str, ours: dict, paper: dict, sd: dict | None = None, keys=METRICS4, modes=MODES,
              col: str = "ours") -> str:
    lines = [f"### {title}", "", f"| mode | metric | {col} | paper | {col} vs paper |", "|---|---|---|---|---|"]
    for mode in modes:
        for k in keys:
            o = ours[mode][k]
            p = paper[_base(mode)].get(k)
            cell = _fmt(k, o) + (f" ± {_fmt(k, sd[mode][k])}" if sd else "")
            lines.append(f"| {mode} | {k} ({UNIT[k][1]}) | {cell} | {_fmt(k, p)} | {_rel(o, p)} |")
    return "\n".join(lines) + "\n"


def _checks(mc: dict, mean: dict, sd: dict, tests: list, shear_change: dict,
            modes=MODES) -> list[tuple[str, bool, str]]:
    out = []
    m1, m2, m3 = modes
    for k in METRICS4:
        ok = mean[m3][k] < mean[m2][k] < mean[m1][k]
        out.append((f"Table 5 ordering {m3} < {m2} < {m1} for {k}", ok,
                    " / ".join(_fmt(k, mean[m][k]) for m in modes)))
    rel_sd = sd[m2]["NMax"] / mean[m2]["NMax"]
    out.append(("mode 2 NMax nearly the same in every trial (SD/mean < 1 %)", rel_sd < 0.01, f"{rel_sd:.2e}"))
    for k in ("In", "NMax"):
        for m in modes:
            rel = mean[m][k] / PAPER_TABLE5[_base(m)][k] - 1
            out.append((f"Table 5 {k} {m} within ±20 % of the paper", abs(rel) <= 0.2, f"{rel * 100:+.1f} %"))
    sig = all(p["significant_0.05"] for t in tests for p in t["pairs"])
    out.append(("Table 2: every pairwise test significant after Holm", sig,
                f"max p_holm = {max(p['p_holm'] for t in tests for p in t['pairs']):.2e}"))
    worst = max(shear_change.values())
    out.append(("Table 6: shear-thinning changes every mean metric by < 1 %", worst < PAPER_TABLE6_CHANGE,
                f"max |change| = {worst * 100:.2f} %"))
    return out


# ----------------------------------------------------------------------------------------- figures
def _figures(run: ResultsDir, t4: dict, mc: dict, pareto: dict, shear: dict, front: np.ndarray, modes=MODES,
             prefix: str = "") -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = []

    def save(fig, name):
        fig.tight_layout()
        save_figure(fig, run.path / (prefix + name))
        made.append(prefix + name)

    fig, ax = plt.subplots(3, 3, figsize=(13, 8), sharex=True)
    for c, mode in enumerate(modes):
        tr = t4["traces"][mode]
        t = tr["t"]
        ax[0, c].plot(t, tr["x_ref"] * 1e3, "k--", label="x*")
        ax[0, c].plot(t, tr["x"] * 1e3, label="x")
        ax[0, c].plot(t, tr["x_m"] * 1e3, alpha=0.7, label="x_m")
        ax[0, c].set_title(mode)
        ax[1, c].plot(t, np.degrees(tr["theta_m"]))
        ax[1, c].ticklabel_format(useOffset=False)
        ax[2, c].plot(t, tr["N"] * 1e6)
        ax[2, c].set_xlabel("t (s)")
    ax[0, 0].set_ylabel("position (mm)")
    ax[0, 0].legend(fontsize=8)
    ax[1, 0].set_ylabel("magnet tilt (deg)")
    ax[2, 0].set_ylabel("N (uN)")
    save(fig, "fig6_time_series.png")

    tr = t4["traces"][modes[2]]
    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    ax[0].plot(tr["t"], (tr["x"] - tr["x_m"]) * 1e3)
    ax[0].set_ylabel("x - x_m (mm)")
    ax[1].plot(tr["t"], np.degrees(tr["theta_m"]))
    ax[1].set_ylabel("tilt (deg)")
    ax[2].plot(tr["t"], tr["N"] * 1e6)
    ax[2].set_ylabel("N (uN)")
    ax[2].set_xlabel("t (s)")
    ax[0].set_title(f"{modes[2].replace('mode3', 'mode 3')}: magnet offset, tilt and normal load (Fig. 7b signals)")
    save(fig, "fig7b_mode3_signals.png")

    fig, ax = plt.subplots(1, 4, figsize=(14, 3.8))
    for a, k in zip(ax, METRICS4):
        f, unit = UNIT[k]
        a.boxplot([mc[m][k] * f for m in modes], tick_labels=modes)
        a.set_title(f"{k} ({unit})")
    save(fig, "fig8_monte_carlo_boxplots.png")

    fig, ax = plt.subplots(figsize=(7, 5))
    sc = ax.scatter(pareto["Er"] * 1e3, pareto["NMax"] * 1e6, c=pareto["n_star"] * 1e6, s=14, cmap="viridis")
    ax.plot(pareto["Er"][front] * 1e3, pareto["NMax"][front] * 1e6, "r.-", label="Pareto front")
    fig.colorbar(sc, label="N* (uN)")
    ax.set_xlabel("Er (mm)")
    ax.set_ylabel("NMax (uN)")
    ax.legend()
    save(fig, "fig9_pareto.png")

    fig, ax = plt.subplots(1, 4, figsize=(14, 3.8))
    x = np.arange(len(modes))
    for a, k in zip(ax, METRICS4):
        f, unit = UNIT[k]
        a.bar(x - 0.2, [mc[m][k].mean() * f for m in modes], 0.4, label="Newtonian")
        a.bar(x + 0.2, [shear[m][k].mean() * f for m in modes], 0.4, label="shear-thinning")
        a.set_xticks(x, modes)
        a.set_title(f"{k} ({unit})")
    ax[0].legend(fontsize=8)
    save(fig, "fig10_shear_thinning.png")
    return made


def _learned_stage(run: ResultsDir, quick: bool, progress: bool, trials: int | None = None, backend=None) -> str:
    """The shipped learned recipes against the paper's controllers on the evaluation suite (``magnav
    benchmark``: held-out tasks included); '' if none is shipped, a note if SB3 is missing."""
    from .benchmark import benchmark, shipped_recipes, summary_table

    if not shipped_recipes():
        return ""
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        return "(skipped: the learned controllers need the `rl` extra)"
    from ..fileio import read_output_record

    folder = run.path / "benchmark"
    if not (folder / "report.json").is_file():
        # an interrupted stage is continued: its finished cells are reused (benchmark --resume checks that
        # they are this stage's, with these settings and this code); a folder from before the record is redone
        # in place (its files replaced, none deleted)
        started = folder.is_dir() and any(folder.iterdir())
        resume = started and read_output_record(folder) is not None
        benchmark(quick=quick, trials=trials if quick else None, out=folder, progress=progress, quiet=True,
                  backend=backend, resume=resume, overwrite=started and not resume)
    return summary_table(json.loads((folder / "report.json").read_text()))


# ----------------------------------------------------------------------------------------- driver
def latest_run(root: Path = Path("results")) -> Path | None:
    runs = sorted(root.glob("reproduce-*"))
    return runs[-1] if runs else None


def reproduce(out: str | None = None, quick: bool = False, resume: bool = False, progress: bool = True,
              trials: int | None = None, quiet: bool = False, _stop_after_chunks: int | None = None,
              backend: str = "local", address: str | None = None, controllers: str | None = None,
              learned: bool = True, seed: int | None = None) -> Path:
    """Regenerate Tables 2, 4, 5, 6 and Figures 6-10 into ``out`` (a new folder by default). ``backend``:
    where the work units run (``execution.py``: "local" in this process, or "ray" on a cluster at
    ``address`` or a local Ray instance); the results and files are the same either way. ``controllers``:
    ``ours`` (the default of a new run), ``paper`` or ``both`` (module docstring); on ``resume`` the run's
    own set, and another one is refused. ``learned=False`` skips the shipped learned controllers' stage.
    ``seed``: the Monte Carlo seed of Tables 5, 2 and 6 (default 7, the paper's); another seed measures the
    same controllers on trials their gains were never tuned on (Table 4 and Figure 9 run the nominal plant
    and keep seed 7's first trial)."""
    from .execution import make_backend

    if controllers is not None:
        controller_sets(controllers)  # a clear error before anything is claimed
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise UserInputError(f"--seed {seed!r}: a non-negative integer (the paper's Monte Carlo seed is 7)")
    be = make_backend(backend, address)
    try:
        return _reproduce(out, quick, resume, progress, trials, quiet, _stop_after_chunks, be, controllers, learned,
                          seed)
    finally:
        be.shutdown()


def _reproduce(out, quick, resume, progress, trials, quiet, _stop_after_chunks, backend, controllers=None,
               learned=True, seed=None) -> Path:
    from ..fileio import check_resumable, discard_unused_outputs, output_dir, read_output_record, record_output

    with discard_unused_outputs():
        if not resume:
            trials = trials or (24 if quick else 500)
            controllers = controllers or "ours"
            settings = {"quick": bool(quick), "trials": trials}
            if controllers != "ours":  # a run of the default set keeps the record it had before the option
                settings["controllers"] = controllers
            if seed is not None and seed != PAPER_SEED:  # likewise a run at the paper's seed
                settings["seed"] = seed
            path = output_dir(out, f"reproduce{'-quick' if quick else ''}", command="reproduce",
                              settings=settings, offers=("--resume",))
            return _stages(path, quick, trials, progress, quiet, _stop_after_chunks, backend, controllers, learned,
                           PAPER_SEED if seed is None else seed)
        path = Path(out) if out else latest_run()
        if path is None or not path.is_dir():
            raise FileNotFoundError(f"--resume: no results folder {out or 'results/reproduce-*'} to resume; "
                                    "run without --resume first")
        rec = read_output_record(path)
        if rec is not None:
            if rec.get("command") != "reproduce":
                check_resumable(path, "reproduce")  # says whose folder it is
            was = rec.get("settings") or {}
        else:  # a folder from before the output record: its settings.json says what it is
            try:
                meta = json.loads((path / "settings.json").read_text())
                was = {"quick": bool(meta["quick"]), "trials": int(meta["trials"])}
                if meta.get("controllers", "ours") != "ours":
                    was["controllers"] = meta["controllers"]
                if meta.get("seed", PAPER_SEED) != PAPER_SEED:
                    was["seed"] = int(meta["seed"])
            except (OSError, ValueError, KeyError, TypeError):
                raise FileNotFoundError(f"--resume: {path} has no readable settings.json: it is not a reproduce "
                                        "folder, or it was cut off before its first file; run again without "
                                        "--resume") from None
        if trials is not None and trials != was.get("trials"):
            raise UserInputError(f"--resume: {path} was started with --trials {was.get('trials')}, not {trials}: "
                                 "resume without --trials, or start a new run with another --out")
        was_seed = int(was.get("seed", PAPER_SEED))
        if seed is not None and seed != was_seed:
            raise UserInputError(f"--resume: {path} was started with --seed {was_seed}, not {seed}: resume without "
                                 "--seed, or start a new run with another --out")
        if quick and not was.get("quick"):
            raise UserInputError(f"--resume: {path} is a full run; resume it without --quick")
        was_sets = was.get("controllers", "ours")
        if controllers is not None and controllers != was_sets:
            raise UserInputError(f"--resume: {path} was started with --controllers {was_sets}, not {controllers}: "
                                 "resume without --controllers, or start a new run with another --out")
        if rec is None:
            record_output(path, "reproduce", was)
        output_dir(path, "reproduce", command="reproduce", settings=was, resume=True)  # checks the code version
        return _stages(path, bool(was.get("quick")), int(was["trials"]), progress, quiet, _stop_after_chunks,
                       backend, was_sets, learned, was_seed)


def _stages(path: Path, quick: bool, trials: int, progress, quiet, _stop_after_chunks, backend,
            controllers: str = "ours", learned_stage: bool = True, seed: int = 7) -> Path:
    from ..controllers.gains import gains_record, load_preset

    run = ResultsDir(path)
    chunk = min(trials, 100)
    sets = controller_sets(controllers)
    if not run.has("settings.json"):
        extra = {} if controllers == "ours" else {"controllers": controllers}
        run.text("settings.json", json.dumps({"quick": quick, "trials": trials, **extra, "seed": seed, "chunk": chunk,
                                              "versions": versions()}, indent=2))
        write_run_record(path, make_config(), {"monte_carlo_seed": seed, "trials_per_mode": trials,
                                               "trial_seeds": trial_seeds(seed, trials), **extra,
                                               "gains": {m: gains_record(load_preset(m))
                                                         for s in sets for m in CONTROLLER_SETS[s]}})
    res = {s: _run_set(run, s, quick, trials, chunk, progress, _stop_after_chunks, backend, seed) for s in sets}
    one = controllers == "ours"
    if one:
        r = res["ours"]
        md = [f"# magnav reproduce{' (quick)' if quick else ''}", "",
              f"Monte Carlo: {trials} trials per mode, seed {seed}; profile P; one parameter set and one set of gains.",
              "Relative differences are ours / paper - 1. Figures: " + ", ".join(r["figures"]) + ".", ""]
        md += _set_md(r, trials, "##", "ours")
    else:
        md = [f"# magnav reproduce{' (quick)' if quick else ''}: controller sets {', '.join(sets)}", "",
              f"Monte Carlo: {trials} trials per mode, seed {seed}; profile P; one parameter set, and one set of gains "
              "per controller set (docs/model.md §5.8): `ours` = mode1 / mode2 / mode3, the project's improved "
              "baselines (R_x with E6's feed-forward); `paper` = mode1-paper / mode2-paper / mode3-paper, the "
              "controllers as the paper's text describes them (feedback on the measured error alone), gains in "
              "configs/controllers/. Relative differences are measured / paper - 1.", "",
              "## Goal (issue 22), per controller set", "",
              f"Table 5 Er, ErMax and NMax within {GOAL_TOL * 100:.0f} % of the paper for every mode, the four "
              "Table 5 orderings, Table 2 significant after Holm, Table 6 below 1 %; Table 4 within "
              f"{GOAL_TOL * 100:.0f} % where the same gains allow it. The gains are fixed in their YAML files; "
              + ("the paper presets were set by hand on the first 20 of seed 7's trials (issue 22), so `--seed 8` "
                 "measures them on trials they never saw." if seed == PAPER_SEED else
                 f"none of seed {seed}'s trials was used to set them."), ""]
        for s in sets:
            g = res[s]["goal"]
            met = sum(ok for _, ok, _ in g["checks"])
            md += [f"### `{s}` ({' / '.join(CONTROLLER_SETS[s])}): {met} of {len(g['checks'])} met", "",
                   "| goal | holds | measured |", "|---|---|---|"]
            md += [f"| {c} | {'yes' if ok else '**missed**'} | {v} |" for c, ok, v in g["checks"]]
            md += ["", g["conflict"], ""]
        for s in sets:
            md += [f"## Controller set `{s}` ({' / '.join(CONTROLLER_SETS[s])})", "",
                   "Figures: " + ", ".join(res[s]["figures"]) + ".", ""]
            md += _set_md(res[s], trials, "###", "ours" if s == "ours" else "measured")
    learned = _learned_stage(run, quick, progress, trials, backend) if learned_stage else ""
    if learned:
        md += ["## The shipped learned controllers against the paper's on the evaluation suite "
               "(`magnav benchmark`; details in benchmark/report.md)", "", learned, ""]
    run.text("report.md", "\n".join(md) + "\n")
    if one:
        summary = res["ours"]["summary"]
    else:
        summary = {"controllers": controllers, "controller_sets": {s: res[s]["summary"] for s in sets},
                   "goal": {s: {"checks": [{"claim": c, "holds": ok, "measured": v}
                                           for c, ok, v in res[s]["goal"]["checks"]],
                                "conflict": res[s]["goal"]["conflict"]} for s in sets}}
    run.text("report.json", json.dumps(summary, indent=2, default=float))
    if not quiet:
        print(f"wrote {path}/report.md")
        for s in sets:
            r = res[s]
            label = "" if one else f" [{s}]"
            print(_table_md(f"Table 5{label} (Monte Carlo, n = {trials} per mode, mean ± SD)", r["mean"],
                            PAPER_TABLE5, r["sd"], modes=r["modes"], col="ours" if s == "ours" else "measured"))
            for c, ok, v in r["checks"]:
                print(f"  [{'ok' if ok else 'MISSED'}] {c}: {v}")
        if not one:
            for s in sets:
                g = res[s]["goal"]
                print(f"\nGoal (issue 22) for `{s}`: {sum(ok for _, ok, _ in g['checks'])} of {len(g['checks'])} met")
                for c, ok, v in g["checks"]:
                    print(f"  [{'ok' if ok else 'MISSED'}] {c}: {v}")
                print("  " + g["conflict"])
        if learned:
            print("\nShipped learned controllers vs the paper's on the evaluation suite, mean per task over the "
                  f"same trials (details: {path}/benchmark/report.md):\n" + learned)
    return path


def _run_set(run: ResultsDir, name: str, quick: bool, trials: int, chunk: int, progress, stop_after, backend,
             seed: int = 7) -> dict:
    """One controller set's stages and everything its report says (tables, tests, checks, goal, figures)."""
    from scipy.stats import spearmanr

    modes, prefix = CONTROLLER_SETS[name], SET_PREFIX[name]
    t4 = _table4(run, progress, backend, modes, prefix)
    mc = _monte_carlo(run, f"{prefix}mc", {}, trials, seed, chunk, progress, stop_after, backend, modes)
    shear = _monte_carlo(run, f"{prefix}shear", {"plant.fluid.shear_thinning": True}, trials, seed, chunk, progress,
                         stop_after, backend, modes)
    pareto = _pareto(run, quick, progress, backend, modes[2], prefix)

    mean = {m: {k: float(np.mean(mc[m][k])) for k in KEYS} for m in modes}
    sd = {m: {k: float(np.std(mc[m][k], ddof=1)) for k in KEYS} for m in modes}
    tests = S.comparison_table({k: {m: mc[m][k] for m in modes} for k in METRICS4})
    shear_mean = {m: {k: float(np.mean(shear[m][k])) for k in KEYS} for m in modes}
    shear_change = {(m, k): abs(shear_mean[m][k] / mean[m][k] - 1) for m in modes for k in METRICS4}
    front = pareto_front(pareto["Er"], pareto["NMax"])
    rho_all = float(spearmanr(pareto["Er"], pareto["NMax"]).statistic)
    rho_front = float(spearmanr(pareto["k_f"][front], pareto["Er"][front]).statistic) if len(front) > 2 else math.nan
    figures = _figures(run, t4, mc, pareto, shear, front, modes, prefix)
    checks = _checks(mc, mean, sd, tests, shear_change, modes)
    t4m = t4["metrics"]
    summary = {"checks": [{"claim": c, "holds": ok, "measured": v} for c, ok, v in checks],
               "table4": t4m, "table5": {"mean": mean, "sd": sd}, "table2": tests,
               "table6": shear_mean, "pareto": {"front": front.tolist(), "rho_all": rho_all,
                                                "rho_front": rho_front},
               "config": to_dict(make_config())}
    return {"name": name, "modes": modes, "t4m": t4m, "mean": mean, "sd": sd, "tests": tests,
            "shear_mean": shear_mean, "pareto": pareto, "front": front, "rho_all": rho_all, "rho_front": rho_front,
            "figures": figures, "checks": checks, "summary": summary, "goal": _goal(mean, t4m, checks, modes)}


def _goal(mean: dict, t4m: dict, checks: list, modes) -> dict:
    """Issue 22's goal for one controller set, and what the measured figures say about Table 4 against 5."""
    t5, t4, missed5, missed4 = [], [], [], []
    for tab, got, paper, out, missed in (("Table 5", mean, PAPER_TABLE5, t5, missed5),
                                         ("Table 4", t4m, PAPER_TABLE4_PRINTED, t4, missed4)):
        for k in ("Er", "ErMax", "NMax"):
            for m in modes:
                rel = got[m][k] / paper[_base(m)][k] - 1
                out.append((f"{tab} {k} {m} within ±{GOAL_TOL * 100:.0f} % of the paper", abs(rel) <= GOAL_TOL,
                            f"{_fmt(k, got[m][k])} {UNIT[k][1]} vs {_fmt(k, paper[_base(m)][k])} ({rel * 100:+.1f} %)"))
                if abs(rel) > GOAL_TOL:
                    missed.append(f"{k} {m} {rel * 100:+.0f} %")
    kept = [c for c in checks if c[0].startswith(("Table 5 ordering", "Table 2", "Table 6"))]
    if not missed4 and not missed5:
        conflict = "Tables 4 and 5 are both within the tolerance with this one set of gains."
    elif not missed5:
        conflict = (f"Conflict: the gains that put Table 5 within {GOAL_TOL * 100:.0f} % miss Table 4 on "
                    f"{len(missed4)} of {len(t4)} figures ({'; '.join(missed4)}): this one set of gains does not "
                    "give both tables.")
    else:
        conflict = (f"Table 5 is missed on {len(missed5)} of {len(t5)} figures ({'; '.join(missed5)}); Table 4 on "
                    f"{len(missed4)} of {len(t4)}" + (f" ({'; '.join(missed4)})." if missed4 else "."))
    return {"checks": t5 + kept + t4, "conflict": conflict}


def _set_md(r: dict, trials: int, h: str, col: str) -> list[str]:
    """The claim checks and Tables 4, 5, 2, 6 and Figure 9 of one controller set (``h``: the checks' heading)."""
    modes, t4m, mean, sd, shear_mean = r["modes"], r["t4m"], r["mean"], r["sd"], r["shear_mean"]
    pareto, front = r["pareto"], r["front"]
    paper4 = PAPER_TABLE4 if modes == MODES else PAPER_TABLE4_PRINTED
    md = [f"{h} Checks against the paper's claims", "", "| claim | holds | measured |", "|---|---|---|"]
    md += [f"| {c} | {'yes' if ok else '**missed**'} | {v} |" for c, ok, v in r["checks"]]
    md += ["", _table_md("Table 4 (nominal plant, sim setting A = -30 mm, omega = 1.26 rad/s, T = 12 s)",
                         t4m, paper4, modes=modes, col=col),
           "N_rms (uN), horizon-independent: " + ", ".join(f"{m} {t4m[m]['N_rms'] * 1e6:.3f}" for m in modes)
           + ". Table 4's In implies >= 110 s runs (C3): In is not comparable at 12 s.", "",
           _table_md(f"Table 5 (Monte Carlo, n = {trials} per mode, mean ± SD)", mean, PAPER_TABLE5, sd,
                     modes=modes, col=col), ""]
    if modes != MODES:  # load measures the start pose does not pin (metrics.py), next to NMax
        md += ["NMax_late (peak load from t = 0.5 s) / N_rms, mean (uN): " + ", ".join(
            f"{m} {mean[m]['NMax_late'] * 1e6:.3f} / {mean[m]['N_rms'] * 1e6:.3f}" for m in modes) + ".", ""]
    md += ["### Table 2 (Kruskal-Wallis; Mann-Whitney U, Holm; Cliff's delta)", "", S.to_markdown(r["tests"]), "",
           "### Table 6 (shear-thinning surrogate vs Newtonian drag, same trials)", "",
           "| mode | metric | Newtonian | shear-thinning | change |", "|---|---|---|---|---|"]
    md += [f"| {m} | {k} | {_fmt(k, mean[m][k])} | {_fmt(k, shear_mean[m][k])} | "
           f"{(shear_mean[m][k] / mean[m][k] - 1) * 100:+.3f} % |" for m in modes for k in METRICS4]
    best = front[np.argmin(pareto["Er"][front])] if len(front) else 0
    md += ["", f"### Figure 9 (Pareto sweep, {len(pareto['Er'])} tunings of {modes[2].replace('mode3', 'mode 3')})",
           "",
           f"Non-dominated tunings: {len(front)}; their N* values (uN): "
           f"{sorted({round(float(v) * 1e6, 2) for v in pareto['n_star'][front]})}.",
           f"Spearman rho(Er, NMax) over all tunings: {r['rho_all']:+.2f}; along the front rho(K_F, Er): "
           f"{r['rho_front']:+.2f}. Lowest-Er tuning: N* = {pareto['n_star'][best] * 1e6:.2f} uN, "
           f"K_F = {pareto['k_f'][best]:.3g}, Er = {pareto['Er'][best] * 1e3:.3f} mm, "
           f"NMax = {pareto['NMax'][best] * 1e6:.3f} uN.",
           "The paper: the Pareto set concentrates at the lowest N*, and along it a stronger inner loop lowers "
           "Er at a modest NMax increase.", ""]
    return md
