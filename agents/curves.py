"""Learning-curve figure of a training run, read from its TensorBoard events (no re-run needed).

    python -m magnav_agents.curves runs/train/ppo-seed0        # writes learning_curve.png in that folder
"""

from __future__ import annotations

import sys
from pathlib import Path

from magnav_gym.fileio import save_figure

PANELS = (("rollout/ep_rew_mean", "episode return", 1.0), ("eval/Er", "Er (mm), eval episodes", 1e3),
          ("eval/NMax", "NMax (uN), eval episodes", 1e6), ("eval/ErMax", "ErMax (mm), eval episodes", 1e3))


def read_scalars(run: Path) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out: dict[str, list[tuple[int, float]]] = {}
    for f in sorted(run.glob("tb/*/events.out.tfevents*")):
        ea = EventAccumulator(str(f))
        ea.Reload()
        for tag in ea.Tags()["scalars"]:
            out.setdefault(tag, []).extend((e.step, e.value) for e in ea.Scalars(tag))
    return {k: sorted(v) for k, v in out.items()}


def plot_learning_curve(run: str | Path, references: dict[str, dict[str, float]] | None = None) -> Path:
    """``references``: e.g. {"mode3": {"eval/Er": 1.25e-3, "eval/NMax": 1.07e-6}} drawn as dashed lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = Path(run)
    data = read_scalars(run)
    if not data:
        raise FileNotFoundError(f"no TensorBoard events under {run}/tb")
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for ax, (tag, label, scale) in zip(axes.ravel(), PANELS):
        if tag in data:
            steps, vals = zip(*data[tag])
            ax.plot(steps, [v * scale for v in vals], label=run.name)
        for name, ref in (references or {}).items():
            if tag in ref:
                ax.axhline(ref[tag] * scale, ls="--", lw=1, color="gray")
                ax.annotate(name, (0, ref[tag] * scale), fontsize=7, color="gray")
        ax.set_ylabel(label)
    for ax in axes[-1]:
        ax.set_xlabel("env steps")
    fig.tight_layout()
    path = run / "learning_curve.png"
    save_figure(fig, path)
    return path


if __name__ == "__main__":
    print(plot_learning_curve(sys.argv[1]))
