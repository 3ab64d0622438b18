"""Stress run of the MagNav-Lumen field, force and table kernels, meant to run under ``NUMBA_BOUNDSCHECK=1``
with an empty ``NUMBA_CACHE_DIR`` (a warm cache would load kernels compiled without the checks);
tests/test_lumen_field.py runs it that way. Any out-of-bounds index raises ``IndexError`` (non-zero exit).

It drives the table lookups at the edges of every grid axis (u = -R, v = 0, theta = 0 and pi/2, offsets a
rounding error inside R, the mirrored and wrapped ranges), coarse and default grids, and random points,
poses and per-point poses through ``lumen_force``, ``lumen_field_H`` and ``LumenForceTable.force``.

    NUMBA_BOUNDSCHECK=1 NUMBA_CACHE_DIR=$(mktemp -d) python tests/stress_lumen_kernels.py --points 200000
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from magnav_gym.params import profile
from magnav_gym.physics.lumen_field import lumen_field_H, lumen_force
from magnav_gym.physics.lumen_table import lumen_force_table


def _edges(R: float) -> np.ndarray:
    """(u, v, theta) at and around every edge of the table's domain, each sign."""
    eps = np.spacing(R)
    us = [-R, -R + eps, -R - eps, R - eps, R - 4 * eps, 0.0, -0.0, 0.3 * R, -R * (1 - 1e-16)]
    vs = [0.0, -0.0, eps, R - eps, -(R - eps), 0.5 * R]
    ts = [0.0, -0.0, math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-16, math.pi, -math.pi, 3 * math.pi / 2,
          np.nextafter(math.pi / 2, 0.0), 1e-300, 40.0]
    return np.array([(u, v, t) for u in us for v in vs for t in ts])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=200_000)
    n = ap.parse_args(argv).points
    P = profile("P")
    z = P.contact.wall_z + P.mo.radius
    rng = np.random.default_rng(0)
    total = 0
    for kw in (dict(half_range=0.01, step=1e-3, theta_step=math.radians(7.0)),
               dict(half_range=0.0123, step=4.1e-4, theta_step=0.0301), {}):
        tab = lumen_force_table(P, **kw)
        e = _edges(tab.half_range)
        G = tab.lookup(e[:, 0], e[:, 1], e[:, 2])
        assert np.isfinite(G).all()
        R = tab.half_range
        u, v = rng.uniform(-1.2 * R, 1.2 * R, n), rng.uniform(-1.2 * R, 1.2 * R, n)
        t = rng.uniform(-4 * math.pi, 4 * math.pi, n)
        G = tab.lookup(u, v, t)
        poses = np.stack([rng.uniform(-0.06, 0.06, n), rng.uniform(-0.06, 0.06, n), t, -t], axis=1)
        F = tab.force(poses[:, :2] + np.stack([u, v], axis=1), poses)
        assert np.isfinite(G).all() and np.isfinite(F).all()
        total += len(e) + 2 * n
        print(f"table {tab.data.shape}: {len(e)} edge and {2 * n} random lookups")
    pts = np.column_stack([rng.uniform(-0.09, 0.09, (n, 2)), z + rng.uniform(-0.001, 0.03, n)])
    poses = np.stack([rng.uniform(-0.06, 0.06, n), rng.uniform(-0.06, 0.06, n), rng.uniform(-7, 7, n),
                      rng.uniform(-7, 7, n)], axis=1)
    F = lumen_force(pts, poses, P)
    H = lumen_field_H(pts, poses[0], P)
    assert np.isfinite(F).all() and np.isfinite(H).all()
    total += 2 * n
    print(f"exact force and field at {n} points each")
    print(f"total {total} kernel evaluations")
    return 0


if __name__ == "__main__":
    sys.exit(main())
