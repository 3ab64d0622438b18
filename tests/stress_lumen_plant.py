"""Stress run of the 2-D plant kernels (physics/lumen_plant.py), meant to run under ``NUMBA_BOUNDSCHECK=1`` with
an empty ``NUMBA_CACHE_DIR`` (a warm cache would load kernels compiled without the checks);
tests/test_lumen_plant.py runs it that way. Any out-of-bounds index raises ``IndexError`` (non-zero exit).

It drives batches (serial and threaded) of every model switch (table and exact force, constraint and
Kelvin-Voigt floor, DC and lag drives, both drag laws, shear thinning, a charged MO, a processing delay and a
setpoint filter) through lumens of 2 points up to hundreds, padded to one batch, with MOs started beyond both
open ends and outside the walls, random and saturating commands (against the end stops), and a reset of the
kept segment (NO_SEG) or a stale one past the end of a shorter lumen.

    NUMBA_BOUNDSCHECK=1 NUMBA_CACHE_DIR=$(mktemp -d) python tests/stress_lumen_plant.py --frames 60
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from magnav_gym.params import profile, replace
from magnav_gym.physics import lumen_plant as L


def _wiggle(rng, m, ds=1e-3):
    """A random smooth centreline of m points at uniform arc length."""
    k = np.cumsum(rng.normal(0, 0.05, m - 1))
    head = np.cumsum(np.concatenate([[rng.uniform(-math.pi, math.pi)], 0.02 * np.tanh(k)]))[:m - 1]
    tan = np.column_stack([np.cos(head), np.sin(head)])
    pts = np.vstack([[0.0, 0.0], np.cumsum(ds * tan, axis=0)]) + rng.uniform(-0.02, 0.02, 2)
    tan = np.vstack([tan, tan[-1]])
    return L.Lumen(pts, tan, ds, rng.uniform(0.0012, 0.004))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=60)
    frames = ap.parse_args(argv).frames
    rng = np.random.default_rng(0)
    base = profile("P")
    variants = [{}, {"numerics.force_model": "exact"}, {"contact.model": "kelvin_voigt"}, {"drive.model": "lag"},
                {"fluid.drag_law": "schiller_naumann", "fluid.shear_thinning": True, "fluid.velocity": 1e-3},
                {"mo.charge": 1e-13, "contact.rolling_k0": 4e-4},
                {"sensor.processing_delay": 0.01, "drive.setpoint_bandwidth": 5.0}]
    total = 0
    for kw in variants:
        lp = L.LumenPlantParams(plant=replace(base, **kw))
        for n in (5, L.PARALLEL_THRESHOLD + 1):
            lums = [_wiggle(rng, int(m)) for m in rng.choice([2, 3, 17, 120, 400], n)]
            lums[0] = L.straight_lumen(0.05, 0.003, ds=0.05)  # two points
            s = L.initial_state(lp, n)
            for i, lu in enumerate(lums):
                j = rng.integers(lu.n_points)
                s[i, L.S_X:L.S_Y + 1] = lu.points[j] + rng.normal(0, 0.5 * lu.half_width, 2)
            s[n // 2, L.S_X:L.S_Y + 1] = lums[n // 2].points[-1] + 0.01 * lums[n // 2].tangents[-1]  # past the end
            s[1, L.S_X:L.S_Y + 1] = lums[1].points[0] - 0.01 * lums[1].tangents[0]  # before the start
            s[2, L.S_SEG] = 10_000.0  # a stale segment beyond the centreline
            batch = L.LumenBatch.of(lums)
            for k in range(frames):
                cmd = np.column_stack([rng.uniform(-0.08, 0.08, n), rng.uniform(-0.08, 0.08, n),
                                       rng.uniform(-10, 10, n), rng.uniform(-4, 4, n)])
                if k % 7 == 0:
                    cmd[:, :2] = s[:, L.S_X:L.S_Y + 1] + rng.normal(0, 0.003, (n, 2))
                s, d = L.lumen_plant_step(s, cmd, lp, batch)
                if k % 13 == 0:
                    s[rng.random(n) < 0.3, L.S_SEG] = L.NO_SEG
                assert np.isfinite(s).all() and np.isfinite(d).all()
                total += n
        print(f"{kw}: ok")
    print(f"total {total} env-frames")
    return 0


if __name__ == "__main__":
    sys.exit(main())
