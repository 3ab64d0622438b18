"""Wall time of one calibration of each kind on this machine (a benchmark, not a test).

    python benchmarks/bench_calibrate.py            # the shipped example log, then the paper's targets
    python benchmarks/bench_calibrate.py --log-only
    python benchmarks/bench_calibrate.py --recovery 12 [--backend ray]   # the recovery study instead
    python benchmarks/bench_calibrate.py --draws 20 [--json out.json]   # issue 25's identifiability test

Prints, per kind: wall time, the work done (plants replayed / closed-loop episodes) and its rate, and
what the fit found (so the timing belongs to a fit that worked). ``--recovery N`` fits the example run
regenerated with N noise realisations (``calibrate.recovery_study``) and prints, per parameter, the
scatter of the errors against the single fits' reported (profile) standard deviations. ``--draws N``
fits N hidden parameter sets drawn within the example's bounds (``calibrate.recovery_cases``: the three
scripted controllers and four scenarios in turn, starts 30 % away, the first ``--frames`` frames of each
log, a small search) and checks issue 25's property: every parameter reported identified within 3 of its
reported standard deviations of the truth in >= 95 % of the fits, none reported identified at < 1 % with
an error > 10 %.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log-only", action="store_true", help="only the log fit (the target fit takes minutes)")
    ap.add_argument("--recovery", type=int, default=0, metavar="N", help="instead: the recovery study over N logs")
    ap.add_argument("--draws", type=int, default=0, metavar="N", help="instead: N drawn hidden sets (issue 25)")
    ap.add_argument("--frames", type=int, default=150, help="--draws: frames of each log fitted (default 150, "
                    "the slow test's)")
    ap.add_argument("--json", default=None, help="--draws: also write the per-fit rows here")
    ap.add_argument("--backend", default="local", choices=["local", "ray"])
    args = ap.parse_args()
    if args.draws:
        return draws(args.draws, args.frames, args.backend, args.json)
    if args.recovery:
        return recovery(args.recovery, args.backend)
    from magnav_gym.experiments.calibrate import calibrate, find_spec

    rows = []
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        out = calibrate(find_spec("calibration/example.yaml"), out=os.path.join(d, "log"), quiet=True,
                        progress=False)
        wall = time.perf_counter() - t
        rep = json.loads((out / "calibration.json").read_text())
        n = rep["optimiser"]["replayed_plants"]
        rows.append(("log fit (example_log.csv, 610 frames, 4 free + latency 0-5)", wall,
                     f"{n} plants replayed, {n * rep['frames'] / wall:,.0f} plant-frames/s; latency "
                     f"{rep['latency']['value']}, k_r0 {rep['parameters']['contact.rolling_k0']['value']:.4g}"))
        if not args.log_only:
            t = time.perf_counter()
            out = calibrate(find_spec("calibration/paper_fit.yaml"), out=os.path.join(d, "paper"), quiet=True,
                            progress=False)
            wall = time.perf_counter() - t
            rep = json.loads((out / "calibration.json").read_text())
            rows.append(("target fit (paper_fit.yaml: Tables 4-5, 3 modes, latency 0-9 + 2 continuous)", wall,
                         f"{rep['episodes']} closed-loop episodes, {rep['episodes'] / wall:,.0f} episodes/s; "
                         f"{rep['within_tolerance']} of {rep['n_cells']} targets within ±15 %"))
    print("| calibration | wall time (s) | note |\n|---|---:|---|")
    for name, wall, note in rows:
        print(f"| {name} | {wall:.1f} | {note} |")


def draws(n: int, frames: int, backend: str, json_path: str | None) -> None:
    from magnav_gym.experiments.calibrate import RECOVERY_SEARCH as DRAW_SEARCH
    from magnav_gym.experiments.calibrate import recovery_cases, recovery_fits, recovery_verdicts
    from magnav_gym.experiments.execution import make_backend

    cases = recovery_cases(n, frames=frames, search=DRAW_SEARCH)
    be = make_backend(backend)
    t = time.perf_counter()
    try:
        rows = recovery_fits(cases, backend=be)
    finally:
        be.shutdown()
    wall = time.perf_counter() - t
    print(f"{n} hidden sets (recovery_cases(seed 0), first {frames} frames, search {DRAW_SEARCH}), {wall:.0f} s on "
          f"the {backend} backend, load average {os.getloadavg()[0]:.1f}\n")
    print("| seed | controller | scenario | latency (fit/true, verdict) | " + " | ".join(
        k.split(".")[-1] + " err / std / local / verdict" for k in rows[0]["params"]) + " | s |")
    print("|---|---|---|---|" + "---|" * len(rows[0]["params"]) + "---:|")
    for r in rows:
        cells = [f"{100 * p['error']:+.2f} % / " + (f"{100 * p['rel_std']:.2f} %" if p["rel_std"] != float("inf")
                                                   else "-") + " / " +
                 (f"{100 * p['local_rel_std']:.2f} %" if p["local_rel_std"] is not None else "-") +
                 f" / {p['identified']}" for p in r["params"].values()]
        print(f"| {r['seed']} | {r['policy']} | {r['scenario']} | {r['latency']}/{r['latency_true']} "
              f"{r['latency_identified']} | " + " | ".join(cells) + f" | {r['wall_seconds']:.0f} |")
    v = recovery_verdicts(rows)
    print(f"\nidentified (fit, parameter) pairs: {v['identified']}; within 3 reported std of the truth: "
          f"{v['within_3_std']} ({100 * v['within_3_std'] / max(v['identified'], 1):.0f} %); fits with every "
          f"identified parameter within: {v['fits_all_within']} of {v['fits']}; identified at < 1 % with an error "
          f"> 10 %: {v['false_precision'] or 'none'}")
    lat_ok = sum(r["latency"] == r["latency_true"] for r in rows if r["latency_identified"] == "yes")
    print(f"latency identified in {sum(r['latency_identified'] == 'yes' for r in rows)} of {n} fits, exact in "
          f"{lat_ok} of those")
    if json_path:
        from pathlib import Path

        Path(json_path).write_text(json.dumps(rows, indent=1, default=float))


def recovery(n: int, backend: str) -> None:
    import numpy as np

    from magnav_gym.experiments.calibrate import EXAMPLE_HIDDEN, recovery_study
    from magnav_gym.experiments.execution import make_backend

    be = make_backend(backend)
    t = time.perf_counter()
    try:
        rows = recovery_study(n, backend=be)
    finally:
        be.shutdown()
    wall = time.perf_counter() - t
    print(f"{n} fits of the example run (episode seeds 0-{n - 1}), {wall:.0f} s on the {backend} backend; latency "
          f"exact in {sum(r['latency'] == EXAMPLE_HIDDEN['sensor.latency_frames'] for r in rows)} of {n}\n")
    print("| parameter | not identifiable | mean error | RMS error | max abs error | within 5 % | median reported "
          "(profile) rel. std | median local (Jacobian) rel. std | RMS error / reported std |\n"
          "|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for k in EXAMPLE_HIDDEN:
        if k not in rows[0]:
            continue
        no = sum(r[k]["identified"] == "no" for r in rows)
        ok = [r for r in rows if r[k]["identified"] != "no"]
        if not ok:
            print(f"| {k} | {no} of {n} fits | | | | | | | |")
            continue
        e = np.array([r[k]["error"] for r in ok])
        sd = np.array([r[k]["rel_std"] for r in ok])
        loc = np.array([r[k]["local_rel_std"] for r in ok], dtype=float)
        rms = float(np.sqrt(np.mean(e ** 2)))
        print(f"| {k} | {no} of {n} fits | {100 * e.mean():+.2f} % | {100 * rms:.2f} % | {100 * np.abs(e).max():.2f} % | "
              f"{np.mean(np.abs(e) < 0.05) * 100:.0f} % | {100 * np.median(sd):.2f} % | {100 * np.nanmedian(loc):.2f} % | "
              f"{rms / np.median(sd):.2f} |")
    print("\nper fit (error %):")
    for r in rows:
        print(f"  seed {r['seed']:2d}: " + ", ".join(f"{k.split('.')[-1]} {100 * r[k]['error']:+.2f}"
                                                   for k in EXAMPLE_HIDDEN if k in r and r[k]["identified"] != "no"))


if __name__ == "__main__":
    main()
