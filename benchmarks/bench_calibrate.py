"""Wall time of one calibration of each kind on this machine (a benchmark, not a test).

    python benchmarks/bench_calibrate.py            # the shipped example log, then the paper's targets
    python benchmarks/bench_calibrate.py --log-only
    python benchmarks/bench_calibrate.py --recovery 12 [--backend ray]   # the recovery study instead

Prints, per kind: wall time, the work done (plants replayed / closed-loop episodes) and its rate, and
what the fit found (so the timing belongs to a fit that worked). ``--recovery N`` fits the example run
regenerated with N noise realisations (``calibrate.recovery_study``) and prints, per parameter, the
scatter of the errors against the single fits' Jacobian standard deviations.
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
    ap.add_argument("--backend", default="local", choices=["local", "ray"])
    args = ap.parse_args()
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
    print("| parameter | mean error | RMS error | max abs error | within 5 % | median Jacobian rel. std | "
          "RMS error / Jacobian std |\n|---|---:|---:|---:|---:|---:|---:|")
    for k in EXAMPLE_HIDDEN:
        if k not in rows[0] or rows[0][k]["rel_std"] is None:
            if k in rows[0]:
                print(f"| {k} | not identifiable in {sum(r[k]['identified'] == 'no' for r in rows)} of {n} fits "
                      "| | | | | |")
            continue
        e = np.array([r[k]["error"] for r in rows])
        sd = np.array([r[k]["rel_std"] for r in rows])
        rms = float(np.sqrt(np.mean(e ** 2)))
        print(f"| {k} | {100 * e.mean():+.2f} % | {100 * rms:.2f} % | {100 * np.abs(e).max():.2f} % | "
              f"{np.mean(np.abs(e) < 0.05) * 100:.0f} % | {100 * np.median(sd):.2f} % | {rms / np.median(sd):.2f} |")
    print("\nper fit (error %):")
    for r in rows:
        print(f"  seed {r['seed']:2d}: " + ", ".join(f"{k.split('.')[-1]} {100 * r[k]['error']:+.2f}"
                                                   for k in EXAMPLE_HIDDEN if k in r and r[k]["rel_std"] is not None))


if __name__ == "__main__":
    main()
