"""Speed of the MagNav-Lumen magnetic force: the exact closed form against the force table, in one process.

Run:  python benchmarks/bench_lumen_force.py            (~1 min)
      python benchmarks/bench_lumen_force.py --quick    (a few seconds)

Each kernel evaluates the force at n points in a compiled loop (the way the plant will call it), after a
warm-up; the rounds are interleaved across the kernels (round r of every kernel, then round r + 1) so that a
noisy, shared machine slows them alike, and the ratios are formed per round (median and min-max printed):

  exact        lumen_field.lumen_half_grad_h2 (analytic Jacobian), random poses and offsets
  exact_fd     the same force by MagNav-v0's fourth-order differences (field.grad_h2_world, 12 field calls)
  table_rand   lumen_table.lumen_table_world at the same random points (a cache miss per lookup)
  table_walk   the same along a slow walk (0.1 um and 1e-5 rad per call, as plant substeps move),
               the cost when the cells stay in the CPU cache
  table_kept   the same walk keeping the cell's trilinear patch across calls (lumen_table_world_cached),
               as MagNav-v0's plant keeps its 1-D cell
  v0_table     MagNav-v0's bilinear 1-D table (forces.table_lookup) at random (dx, theta), for scale

It also prints the public entry points' throughput (lumen_force and LumenForceTable.force on arrays, input
checks included), the table's size and build time, and its error against the exact force. Nothing is
asserted (speed is measured here, never in tests).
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

from magnav_gym.params import profile  # noqa: E402
from magnav_gym.physics.field import grad_h2_world  # noqa: E402
from magnav_gym.physics.forces import FD_STEP, force_table, table_lookup  # noqa: E402
from magnav_gym.physics.lumen_field import lumen_force, lumen_half_grad_h2, to_yaw_frame  # noqa: E402
from magnav_gym.physics.lumen_table import (LUMEN_NO_CELL, lumen_force_table, lumen_table_world,  # noqa: E402
                                            lumen_table_world_cached)

FULL_SCALE = 2.5e-6  # N


@nb.njit(cache=True)
def _exact(off, poses, a, b, c):
    s = 0.0
    for i in range(off.shape[0]):
        g = lumen_half_grad_h2(off[i, 0], off[i, 1], off[i, 2], poses[i, 2], poses[i, 3], a, b, c)
        s += g[0] + g[1] + g[2]
    return s


@nb.njit(cache=True)
def _exact_fd(off, poses, a, b, c):
    s = 0.0
    for i in range(off.shape[0]):
        u, v = to_yaw_frame(off[i, 0], off[i, 1], poses[i, 2])
        g = grad_h2_world(u, v, off[i, 2], poses[i, 3], a, b, c, FD_STEP)
        s += g[0] + g[1] + g[2]
    return s


@nb.njit(cache=True)
def _table(data, meta, off, poses):
    s = 0.0
    for i in range(off.shape[0]):
        g = lumen_table_world(data, meta, off[i, 0], off[i, 1], poses[i, 2], poses[i, 3])
        s += g[0] + g[1] + g[2]
    return s


@nb.njit(cache=True)
def _table_walk(data, meta, n, dx0, dy0, psi0, theta0):
    s = 0.0
    for i in range(n):
        k = i % 50_000  # back and forth within 5 mm, 0.5 rad: the MO stays in the table's range
        g = lumen_table_world(data, meta, dx0 + 1e-7 * k, dy0 - 0.5e-7 * k, psi0 + 1e-5 * k, theta0 + 1e-5 * k)
        s += g[0] + g[1] + g[2]
    return s


@nb.njit(cache=True)
def _table_kept(data, meta, n, dx0, dy0, psi0, theta0):
    s = 0.0
    cell = LUMEN_NO_CELL
    for i in range(n):
        k = i % 50_000
        gx, gy, gz, cell = lumen_table_world_cached(data, meta, cell, dx0 + 1e-7 * k, dy0 - 0.5e-7 * k,
                                                    psi0 + 1e-5 * k, theta0 + 1e-5 * k)
        s += gx + gy + gz
    return s


@nb.njit(cache=True)
def _v0_table(data, meta, dx, theta):
    s = 0.0
    for i in range(dx.shape[0]):
        g = table_lookup(data, meta, dx[i], theta[i])
        s += g[0] + g[1]
    return s


def _rate(fn, n) -> float:
    t0 = time.perf_counter()
    fn()
    return n / (time.perf_counter() - t0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer points and rounds (smoke test)")
    ap.add_argument("--rounds", type=int, default=None, help="interleaved rounds (default 5, quick 2)")
    args = ap.parse_args(argv)
    n = 20_000 if args.quick else 200_000
    rounds = args.rounds or (2 if args.quick else 5)
    P = profile("P")
    a, b, c = 0.5 * P.magnet.side_x, 0.5 * P.magnet.side_y, 0.5 * P.magnet.side_z
    z_mo = P.contact.wall_z + P.mo.radius

    t0 = time.perf_counter()
    tab = lumen_force_table(P)
    t_tab = time.perf_counter() - t0
    tab1 = force_table(P)

    rng = np.random.default_rng(0)
    R = tab.half_range
    poses = np.stack([rng.uniform(-0.06, 0.06, n), rng.uniform(-0.06, 0.06, n),
                      rng.uniform(-math.pi, math.pi, n), rng.uniform(-math.pi / 2, math.pi / 2, n)], axis=1)
    u, v = rng.uniform(-R, R, n), rng.uniform(-R, R, n)
    cp, sp = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    off = np.stack([cp * u - sp * v, sp * u + cp * v, np.full(n, P.magnet.depth)], axis=1)
    dx1, th1 = rng.uniform(-0.04, 0.04, n), poses[:, 3].copy()

    kernels = {
        "exact": lambda: _exact(off, poses, a, b, c),
        "exact_fd": lambda: _exact_fd(off, poses, a, b, c),
        "table_rand": lambda: _table(tab.data, tab.meta, off, poses),
        "table_walk": lambda: _table_walk(tab.data, tab.meta, n, -0.004, 0.002, 0.3, 0.9),
        "table_kept": lambda: _table_kept(tab.data, tab.meta, n, -0.004, 0.002, 0.3, 0.9),
        "v0_table": lambda: _v0_table(tab1.data, tab1.meta, dx1, th1),
    }
    for fn in kernels.values():  # warm-up: compile or load, touch the tables
        fn()
    rates = {k: [] for k in kernels}
    for _ in range(rounds):
        for k, fn in kernels.items():
            rates[k].append(_rate(fn, n))

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, numba {nb.__version__}; "
          f"{n:,} points x {rounds} interleaved rounds (one thread)")
    print(f"table: shape {tab.data.shape} float32, {tab.data.nbytes / 1e6:.1f} MB, R = {R * 1e3:g} mm, "
          f"step {tab.step * 1e3:g} mm, theta step {math.degrees(tab.theta_step):g} deg; "
          f"obtained in {t_tab:.2f} s (build or disk cache; build alone {tab.build_seconds:.2f} s)")
    print("\n| kernel | M forces/s (median) | min-max | ns per force |")
    print("|---|---|---|---|")
    for k, r in rates.items():
        med = statistics.median(r)
        print(f"| {k} | {med / 1e6:.2f} | {min(r) / 1e6:.2f}-{max(r) / 1e6:.2f} | {1e9 / med:.0f} |")
    print("\nratios per round (median, min-max):")
    for num, den in (("table_rand", "exact"), ("table_walk", "exact"), ("table_kept", "exact"),
                     ("table_kept", "table_walk"), ("exact", "exact_fd"), ("table_walk", "v0_table")):
        q = [x / y for x, y in zip(rates[num], rates[den])]
        print(f"  {num} / {den}: {statistics.median(q):.1f}x ({min(q):.1f}-{max(q):.1f})")

    m = 2_000 if args.quick else 20_000
    pts = np.column_stack([poses[:m, :2] + off[:m, :2], np.full(m, z_mo)])
    lumen_force(pts[:10], poses[:10], P)
    tab.force(pts[:10, :2], poses[:10])
    api = {"lumen_force": [], "LumenForceTable.force": []}
    for _ in range(rounds):
        api["lumen_force"].append(_rate(lambda: lumen_force(pts, poses[:m], P), m))
        api["LumenForceTable.force"].append(_rate(lambda: tab.force(pts[:, :2], poses[:m]), m))
    print(f"\npublic API on arrays of {m:,} points (input checks included): "
          + ", ".join(f"{k} {statistics.median(r) / 1e6:.2f} M/s" for k, r in api.items()))

    exact = lumen_force(pts, poses[:m], P)
    err = np.abs(tab.force(pts[:, :2], poses[:m]) - exact).max(axis=1) / FULL_SCALE
    print(f"table error against the exact force at {m:,} random floor points (|u|, |v| < R): "
          f"max {err.max():.2e}, mean {err.mean():.2e} of {FULL_SCALE:g} N")


if __name__ == "__main__":
    main()
