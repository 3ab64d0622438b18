"""Wall time of one calibration of each kind on this machine (a benchmark, not a test).

    python benchmarks/bench_calibrate.py            # the shipped example log, then the paper's targets
    python benchmarks/bench_calibrate.py --log-only

Prints, per kind: wall time, the work done (plants replayed / closed-loop episodes) and its rate, and
what the fit found (so the timing belongs to a fit that worked).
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
    args = ap.parse_args()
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


if __name__ == "__main__":
    main()
