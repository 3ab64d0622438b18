"""Speed of the 2-D plant step (physics/lumen_plant.py) next to MagNav-v0's plant_step, in one process.

Run:  python benchmarks/bench_lumen_plant.py            (~1 min after compilation)
      python benchmarks/bench_lumen_plant.py --quick    (a few seconds)

Each case advances a batch of N plants by whole frames through the in-place hot-path entry (``advance`` of
each module, as the envs call it: no input checks, no copies), after a warm-up, with a command that moves
the magnet so that the MO rolls and rests as in an episode. Rounds are interleaved across the cases (round r
of every case, then round r + 1) so that a noisy shared machine slows them alike; ratios are formed per
round (median and min-max printed). Env-steps/s = N frames advanced per second (one frame = one camera
period, 1/30 s of simulated time in ``substeps`` substeps).

  1d     MagNav-v0's plant (plant.advance), table force
  2d     the 2-D plant, table force (the default), a straight lumen, the MO clear of the side walls
  2d_wall  the same with the MO pressed against a side wall of an arc lumen (the side-wall path every substep)
  2d_exact the 2-D plant with the exact force (analytic Jacobian)

N = 1 runs serially, N = 1024 on the threaded path (both modules switch at 64). Nothing is asserted.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time

import numba as nb
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from magnav_gym.params import profile, replace  # noqa: E402
from magnav_gym.physics import lumen_plant as L  # noqa: E402
from magnav_gym.physics import plant as P  # noqa: E402


def _arc(radius=0.03, angle=1.5, width=0.004, ds=5e-4):
    m = int(math.ceil(radius * angle / ds)) + 1
    ph = -0.5 * math.pi + np.linspace(0.0, angle, m)
    pts = np.column_stack([radius * np.cos(ph), 0.03 + radius * np.sin(ph)])
    return L.Lumen(pts, np.column_stack([-np.sin(ph), np.cos(ph)]), radius * angle / (m - 1), 0.5 * width)


class Case:
    """One batch of one plant, advanced frame by frame with a moving command."""

    def __init__(self, kind: str, n: int):
        self.kind, self.n = kind, n
        pp = profile("P")
        if kind == "2d_exact":
            pp = replace(pp, **{"numerics.force_model": "exact"})
        self.pp = pp
        self.k = 0
        self.diag_1d = np.zeros((n, len(P.DIAG_FIELDS)))
        if kind == "1d":
            self.state = P.initial_state(pp, n)
            self.packed = P.pack_batch(pp)[np.zeros(n, dtype=int)]
            self.ref = P.reference_array(n)
            self.table = P.force_table(pp)
            self.cmd = np.zeros((n, 2))
        else:
            lp = L.LumenPlantParams(plant=pp)
            self.lumen = L.LumenBatch.of(_arc() if kind == "2d_wall" else L.straight_lumen(0.2, 0.004, (-0.1, 0.0)))
            xy0 = (0.0, 0.0)
            self.state = L.initial_state(lp, n, xy0=xy0)
            pk, lpk = L.pack_lumen_batch(lp)
            self.packed, self.lpacked = pk[np.zeros(n, dtype=int)], lpk[np.zeros(n, dtype=int)]
            self.ref = L.reference_hold(n, 0.0, 0.0)
            self.tables = L.force_arrays(pp)
            self.cmd = np.zeros((n, 4))
            self.diag = np.zeros((n, len(L.DIAG_FIELDS)))

    def frames(self, count: int) -> None:
        pp = self.pp
        for _ in range(count):
            t = self.k / 30.0
            self.k += 1
            if self.kind == "1d":
                self.cmd[:, 0] = 0.01 * math.sin(2.0 * t)
                self.cmd[:, 1] = 0.5 * math.sin(1.3 * t)
                P.advance(self.state, self.cmd, self.packed, self.ref, self.table, pp.substeps, pp.substep,
                          self.diag_1d)
            else:
                self.cmd[:, 0] = 0.01 * math.sin(2.0 * t)
                # the wall case pulls the MO against the arc's inner wall (+y of its start)
                self.cmd[:, 1] = 0.008 if self.kind == "2d_wall" else 0.0
                self.cmd[:, 2] = 0.3 * math.sin(0.7 * t) if self.kind != "2d" else 0.0
                self.cmd[:, 3] = 0.5 * math.sin(1.3 * t)
                L.advance(self.state, self.cmd, self.packed, self.lpacked, self.ref, self.tables, self.lumen,
                          pp.substeps, pp.substep, self.diag)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames and rounds (smoke test)")
    ap.add_argument("--rounds", type=int, default=None, help="interleaved rounds (default 5, quick 2)")
    args = ap.parse_args(argv)
    rounds = args.rounds or (2 if args.quick else 5)
    budget = {1: 60 if args.quick else 600, 1024: 2 if args.quick else 10}  # frames per round
    kinds = ("1d", "2d", "2d_wall", "2d_exact")
    cases = {(k, n): Case(k, n) for n in budget for k in kinds}
    t0 = time.perf_counter()
    for c in cases.values():  # compile or load, build or load the tables, settle the first frames
        c.frames(3)
    warm = time.perf_counter() - t0
    rates = {key: [] for key in cases}
    for _ in range(rounds):
        for key, c in cases.items():
            f = budget[key[1]]
            t = time.perf_counter()
            c.frames(f)
            rates[key].append(f * key[1] / (time.perf_counter() - t))
    side = {key: float(np.mean(c.diag[:, L.D_SIDE_TIME] > 0)) for key, c in cases.items() if key[0] != "1d"}
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, numba {nb.__version__}, "
          f"{nb.config.NUMBA_NUM_THREADS} threads; {rounds} interleaved rounds; warm-up {warm:.1f} s; "
          f"{cases[('1d', 1)].pp.substeps} substeps per frame")
    print("\n| case | N | env-steps/s (median) | min-max | x 1d (median, min-max) | MO on a side wall |")
    print("|---|---|---|---|---|---|")
    for (k, n), r in rates.items():
        base = rates[("1d", n)]
        ratio = [a / b for a, b in zip(r, base)]
        wall = f"{side[(k, n)]:.0%}" if k != "1d" else "-"
        print(f"| {k} | {n} | {statistics.median(r):,.0f} | {min(r):,.0f}-{max(r):,.0f} | "
              f"{statistics.median(ratio):.2f} ({min(ratio):.2f}-{max(ratio):.2f}) | {wall} |")


if __name__ == "__main__":
    main()
