"""``magnav compare``: learned and scripted controllers on the same seeds, with the statistics of Table 2.

Three settings, each with every policy facing the same sampled plants and noise:

* ``table4`` -- the nominal plant in the Sec. 3 simulation setting (one run per policy), beside the
  paper's Table 4 values;
* ``monte_carlo`` -- the Monte Carlo protocol (n trials, seed 7, Table 1 perturbations plus k_r0);
* ``robustness`` -- wider than training saw: sigma 0.3 on mu_F, k_frD, drive coupling and k_r0, twice
  the camera noise and a one-frame camera latency.

For the last two: mean ± SD per policy, Kruskal-Wallis, pairwise Mann-Whitney U with Holm and Cliff's
delta, and boxplots. Files are written atomically into ``out``.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..config import make_config, write_run_record
from ..fileio import atomic_write_text, save_figure, save_npz
from . import stats as S
from .evaluate import load_policy, policy_env_config, summarize, summary_markdown
from .reproduce import METRICS4, PAPER_TABLE4, UNIT, _fmt
from .rollout import rollout, trial_seeds

WIDE = (
    {"param": "fluid.drag_coefficient", "sigma": 0.3},
    {"param": "contact.dynamic_friction", "sigma": 0.3, "maximum": 0.25},  # F0 < k_frS N (paper)
    {"param": "drive.coupling", "sigma": 0.3},
    {"param": "contact.rolling_k0", "sigma": 0.3},
)
SETTINGS = {  # dotted overrides on top of the base env config
    "monte_carlo": {},
    "robustness": {"randomization.perturbations": list(WIDE), "plant.sensor.position_noise": 1e-4,
                   "plant.sensor.latency_frames": 1},
}


def compare(policies=("mode1", "mode2", "mode3", "ppo"), trials: int = 500, seed: int = 7,
            out: str | None = None, progress: bool = True, quiet: bool = False, config=None) -> Path:
    """``config``: the base env for every policy (scripted policies adapt to its action mapping; learned
    ones need the one they were trained in). Default: the env of the first shipped learned policy listed,
    else MagNav-v0's default."""
    outdir = Path(out) if out else Path("results") / "compare"
    outdir.mkdir(parents=True, exist_ok=True)
    seeds = trial_seeds(seed, trials)
    if config is None:
        config = next((c for c in map(policy_env_config, policies) if c is not None), None)
    base = make_config(config)
    md = [f"# magnav compare: {', '.join(policies)} ({trials} trials per setting, seed {seed})", "",
          f"Base env: {config or 'MagNav-v0 default'}.", ""]
    report: dict = {"policies": list(policies), "trials": trials, "seed": seed}

    cfg4 = make_config(base, scenario_name="sim", overrides={"randomization.enabled": False})
    t4 = {}
    for name in policies:
        r = rollout(load_policy(name, cfg4), cfg4, seeds[:1], progress=progress, desc=f"table4 {name}")
        t4[name] = {k: float(r.metrics[k][0]) for k in METRICS4 + ("N_rms",)}
    md += ["## Table 4 setting (nominal plant, A = -30 mm, omega = 1.26 rad/s, 12 s)", "",
           "| policy | " + " | ".join(f"{k} ({UNIT[k][1]})" for k in METRICS4) + " |",
           "|---" * (len(METRICS4) + 1) + "|"]
    md += [f"| {n} | " + " | ".join(_fmt(k, t4[n][k]) for k in METRICS4) + " |" for n in policies]
    md += [f"| paper {m} | " + " | ".join(_fmt(k, PAPER_TABLE4[m].get(k)) for k in METRICS4) + " |"
           for m in ("mode1", "mode2", "mode3")]
    md += ["", "The paper's Table 4 In implies runs of >= 110 s (MODEL.md C3): compare NMax and Er.", ""]
    report["table4"] = t4

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for setting, raw in SETTINGS.items():
        cfg = make_config(base, overrides=raw)
        metrics = {}
        for name in policies:
            r = rollout(load_policy(name, cfg), cfg, seeds, progress=progress, desc=f"{setting} {name}")
            metrics[name] = r.metrics
        summ = {n: summarize(m) for n, m in metrics.items()}
        tests = S.comparison_table({k: {n: metrics[n][k] for n in policies} for k in METRICS4})
        md += [f"## {setting.replace('_', ' ')}", "", summary_markdown(summ), "", S.to_markdown(tests), ""]
        report[setting] = {"summary": summ, "tests": tests}
        fig, ax = plt.subplots(1, 4, figsize=(15, 3.8))
        for a, k in zip(ax, METRICS4):
            f, unit = UNIT[k]
            a.boxplot([metrics[n][k] * f for n in policies], tick_labels=list(policies))
            a.set_title(f"{k} ({unit})")
            a.tick_params(axis="x", labelrotation=30)
        fig.suptitle(setting.replace("_", " "))
        fig.tight_layout()
        save_figure(fig, outdir / f"{setting}_boxplots.png")
        save_npz(outdir / f"{setting}.npz", **{f"{n}__{k}": metrics[n][k] for n in policies for k in metrics[n]})
    atomic_write_text(outdir / "compare.md", "\n".join(md) + "\n")
    atomic_write_text(outdir / "compare.json", json.dumps(report, indent=2, default=float))
    write_run_record(outdir, base, {"seed": seed, "trial_seeds": seeds}, {"settings": SETTINGS})
    if not quiet:
        print("\n".join(md))
        print(f"wrote {outdir}/compare.md, compare.json, *_boxplots.png")
    return outdir
