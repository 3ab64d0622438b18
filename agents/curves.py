"""Learning-curve figure of a training run, read from its TensorBoard events (no re-run needed).

    python -m magnav_agents.curves runs/train/ppo-seed0        # writes learning_curve.png in that folder
    python -m magnav_agents.curves logs/tb/MagNav-v0 --out curve.png   # an rl_zoo3 run (--tensorboard-log)

Reads every event file under the folder (``magnav train``'s ``tb/<name>_<k>/`` and rl_zoo3's
``<tensorboard-log>/<env id>/<ALGO>_<k>/`` alike) with TensorBoard's own event reader (``tensorboard`` is in
the ``rl`` extra; tbparse would read the same files through pandas and adds nothing here), and an rl_zoo3 /
``EvalCallback`` ``evaluations.npz`` when no event file has evaluation returns. Several runs under one folder
(seeds, zoo runs) are drawn as one line each. Only the panels with data are drawn; a series of one point is
drawn as a marker.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from magnav_gym.fileio import save_figure

# (tag, axis label, scale): magnav train logs all of them; SB3's EvalCallback (rl_zoo3 --eval-freq) logs
# eval/mean_reward; rollout/ep_rew_mean comes from SB3 whenever episodes end
PANELS = (("rollout/ep_rew_mean", "episode return", 1.0),
          ("eval/mean_reward", "eval return (EvalCallback)", 1.0),
          ("eval/Er", "Er (mm), eval episodes", 1e3),
          ("eval/NMax", "NMax (uN), eval episodes", 1e6),
          ("eval/ErMax", "ErMax (mm), eval episodes", 1e3),
          ("eval/cost", "episode cost, eval episodes", 1.0))


def _run_of(events: Path, root: Path) -> str:
    """The run an event file belongs to: magnav train writes ``<run>/tb/<name>_<k>/`` (a resumed run adds a
    ``_<k+1>`` folder that continues the same steps), rl_zoo3 ``<tb>/<env id>/<ALGO>_<k>/`` (one run each)."""
    rel = events.parent.relative_to(root)
    parts = rel.parts
    if "tb" in parts:
        return str(Path(*parts[:parts.index("tb")])) if parts.index("tb") else "."
    return str(rel)


def read_runs(run: str | Path) -> dict[str, dict[str, list[tuple[int, float]]]]:
    """{run label: {tag: [(step, value), ...]}} for every TensorBoard event file under ``run`` (any depth),
    grouped by run (``_run_of``); a run with no event file but an ``evaluations.npz`` (SB3's EvalCallback,
    rl_zoo3 --eval-freq) gets ``eval/mean_reward`` from it."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = Path(run)
    if not run.is_dir():
        raise FileNotFoundError(f"{run} is not a folder: pass a training run's folder (magnav train --out, or "
                                "the folder rl_zoo3's --tensorboard-log wrote)")
    runs: dict[str, dict[str, list[tuple[int, float]]]] = {}
    for f in sorted(run.rglob("events.out.tfevents*")):
        ea = EventAccumulator(str(f), size_guidance={"scalars": 0})  # 0: keep every point
        ea.Reload()
        out = runs.setdefault(_run_of(f, run), {})
        for tag in ea.Tags()["scalars"]:
            out.setdefault(tag, []).extend((int(e.step), float(e.value)) for e in ea.Scalars(tag))
    if not any("eval/mean_reward" in r for r in runs.values()):
        for f in sorted(run.rglob("evaluations.npz")):
            with np.load(f) as z:  # EvalCallback's log: timesteps (k,), results (k, episodes)
                runs.setdefault(str(f.parent.relative_to(run)), {})["eval/mean_reward"] = [
                    (int(t), float(np.mean(r))) for t, r in zip(z["timesteps"], z["results"])]
    return {name: {k: sorted(v) for k, v in r.items()} for name, r in runs.items()}


def read_scalars(run: str | Path) -> dict[str, list[tuple[int, float]]]:
    """Every scalar under ``run``, all runs merged: {tag: [(step, value), ...]} sorted by step (for one
    training run's folder; ``read_runs`` keeps several runs apart)."""
    out: dict[str, list[tuple[int, float]]] = {}
    for r in read_runs(run).values():
        for k, v in r.items():
            out.setdefault(k, []).extend(v)
    return {k: sorted(v) for k, v in out.items()}


def plot_learning_curve(run: str | Path, references: dict[str, dict[str, float]] | None = None,
                        out: str | Path | None = None) -> Path:
    """``learning_curve_figure`` written to ``out`` (default ``<run>/learning_curve.png``)."""
    fig = learning_curve_figure(run, references)
    path = Path(out) if out is not None else Path(run) / "learning_curve.png"
    save_figure(fig, path)
    return path


def learning_curve_figure(run: str | Path, references: dict[str, dict[str, float]] | None = None):
    """The figure of the panels of ``PANELS`` that have data, one line per run under ``run``.
    ``references``: e.g. {"mode3": {"eval/Er": 1.25e-3, "eval/NMax": 1.07e-6}} drawn as dashed lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = Path(run)
    runs = read_runs(run)
    panels = [p for p in PANELS if any(r.get(p[0]) for r in runs.values())]
    if not panels:
        found = ", ".join(sorted({t for r in runs.values() for t in r})[:12]) or "none"
        raise FileNotFoundError(f"no learning-curve scalars under {run} (looked for {', '.join(p[0] for p in PANELS)}"
                                f" in TensorBoard event files and evaluations.npz; tags found: {found}); was the "
                                "run trained with TensorBoard logging (rl_zoo3: --tensorboard-log DIR)?")
    cols = 1 if len(panels) == 1 else 2
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 3.2 * rows), sharex=True, squeeze=False)
    for ax, (tag, label, scale) in zip(axes.ravel(), panels):
        steps = (0,)
        for name, r in runs.items():
            if r.get(tag):
                steps, vals = zip(*r[tag])
                ax.plot(steps, [v * scale for v in vals], marker="o" if len(steps) == 1 else None,
                        label=run.name if name == "." else name)
        if len(runs) > 1:
            ax.legend(fontsize=7)
        for name, ref in (references or {}).items():
            if tag in ref:
                ax.axhline(ref[tag] * scale, ls="--", lw=1, color="gray")
                ax.annotate(name, (steps[0], ref[tag] * scale), fontsize=7, color="gray")
        ax.set_ylabel(label)
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)  # the grid's spare cell
    for c in range(cols):  # the lowest visible panel of each column carries the x label
        col = [axes[r, c] for r in range(rows) if axes[r, c].get_visible()]
        if col:
            col[-1].set_xlabel("env steps")
            col[-1].xaxis.set_tick_params(labelbottom=True)
    fig.tight_layout()
    return fig


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m magnav_agents.curves",
                                 description="Learning-curve figure of a training run from its TensorBoard events.")
    ap.add_argument("run", help="the run's folder (magnav train --out, or rl_zoo3's --tensorboard-log folder)")
    ap.add_argument("--out", help="the figure's path (default RUN/learning_curve.png)")
    args = ap.parse_args(argv)
    try:
        print(plot_learning_curve(args.run, out=args.out))
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
