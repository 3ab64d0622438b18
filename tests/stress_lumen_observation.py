"""Stress run of the path-frame observation kernel (envs/lumen_observation.py), meant to run under
``NUMBA_BOUNDSCHECK=1`` with an empty ``NUMBA_CACHE_DIR`` (a warm cache would load kernels compiled without the
checks); tests/test_lumen_observation.py runs it that way. Any out-of-bounds index raises ``IndexError``
(non-zero exit).

It drives batches (serial and threaded) over lumens of every family and two-point segments, coarse and fine
samples, one lumen per env and one shared, with MOs inside, on and beyond the walls, beyond both ends and far
away, references before, along and beyond the route, stale and out-of-range previous segments, slots replaced
by larger and smaller lumens, env subsets, both wall modes and look-aheads up to 0.1 m.

    NUMBA_BOUNDSCHECK=1 NUMBA_CACHE_DIR=$(mktemp -d) python tests/stress_lumen_observation.py --rounds 20
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from magnav_gym.envs import lumen_observation as O
from magnav_gym.physics import lumen_geometry as G


def _lumens(rng, n):
    out = []
    for k in range(n):
        fam = G.LUMEN_FAMILIES[k % len(G.LUMEN_FAMILIES)]
        lumen = G.draw_lumen(fam, rng) if k % 7 else G.Lumen(centerline=((0.0, 0.0), (0.004, 0.001)), width=3e-3)
        out.append(lumen.arrays(ds_max=float(rng.choice([2.5e-4, 1e-3, lumen.width]))))
    return out


def _points(rng, a, n):
    """MO positions: near the centrelines (inside, at and beyond the walls), past the ends, far away."""
    rows = rng.integers(0, len(a.points), n)
    nrm = np.stack([-a.tangents[rows, 1], a.tangents[rows, 0]], axis=1)
    xy = a.points[rows] + nrm * rng.uniform(-3.0, 3.0, (n, 1)) * a.half_width
    ends = rng.random(n) < 0.1
    xy[ends] = a.target_points[rng.choice([0, -1], ends.sum())] + rng.normal(0, 0.01, (ends.sum(), 2))
    far = rng.random(n) < 0.03
    xy[far] = rng.uniform(-1e3, 1e3, (far.sum(), 2))
    return xy


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=20)
    rounds = ap.parse_args(argv).rounds
    rng = np.random.default_rng(0)
    calls = 0
    O.FEATURES_PARALLEL_THRESHOLD = 64  # the envs thread the kernel only from 8192 envs; cover it at 70
    for walls in O.WALLS:
        params = O.PathObservationParams(lookahead=(0.0, 0.001, 0.03, 0.1), walls=walls)
        for n in (3, 70):  # serial and threaded
            lumens = _lumens(rng, n)
            for obs in (O.LumenObserver(lumens, params=params), O.LumenObserver(lumens[1], n, params)):
                width = len(obs.layout)
                for r in range(rounds):
                    if r % 5 == 4 and len(obs._hw) > 1:  # a larger or smaller lumen into a slot
                        obs.set_lumen(int(rng.integers(len(obs._hw))), _lumens(rng, 1)[0])
                    slots = [lumens[int(obs.slot[i])] if len(obs._hw) > 1 else lumens[1] for i in range(n)]
                    xy = np.concatenate([_points(rng, a, 1) for a in slots])
                    s_ref = rng.uniform(-0.02, 0.2, n)
                    if r % 3 == 2:  # stale, foreign and out-of-range previous segments
                        obs.track[:] = rng.integers(-5, 5000, obs.track.shape)
                    envs = rng.permutation(n)[:max(1, n // 2)] if r % 2 else None
                    rows = n if envs is None else len(envs)
                    out = np.empty((rows, 2 + width), dtype=np.float32 if r % 2 else np.float64)
                    obs.compute(xy, s_ref, out, envs=envs, col0=2, scaled=bool(r % 2))
                    if not np.isfinite(out[:, 2:]).all():
                        print("non-finite features", walls, n, r)
                        return 1
                    calls += 1
    print(f"total {calls} batched calls in bounds")
    return 0


if __name__ == "__main__":
    sys.exit(main())
