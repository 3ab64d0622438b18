"""Compute per control step of LumenMPPI (controllers/lumen_mppi.py) against the 30 Hz real-time budget, in one
process, with the single env's step as the baseline measured in the same rounds.

Run:  python benchmarks/bench_lumen_mppi.py                (~20 s on a quiet machine, minutes when loaded)
      python benchmarks/bench_lumen_mppi.py --quick        (a few seconds)
      python benchmarks/bench_lumen_mppi.py --accuracy     (also the coarse planner model against the env's)

Each case is an env of ``--env`` (seed 0) driven by its own LumenMPPI; a round advances every case by
``--frames`` control steps (predict, then env.step) and times the predict calls; the baseline case steps its own
env with LumenMode1's actions and times env.step alone. Rounds are interleaved across the cases so a noisy
shared machine slows them alike; the ratios are formed per round (median and min-max printed):

  ms/step      predict() time per control step (sampling, K x H rollouts, weighting, shift): wall clock, and
               the process's CPU time (what the step costs on a core of its own: the VM is shared)
  x budget     ms/step / (1000 / camera rate) ms: < 1 is real time
  x env.step   ms/step / the same round's single-env step time (the env's own cost per frame), wall and CPU

``--accuracy``: along LumenMode1 episodes of MagNav-Lumen-Arc-v0 and -v0 (seed 1, 200 frames), one frame of the
planner's model with substep_factor f from the env's state and command against the env's own frame: MO
position after the frame and the relative error of the frame's tracking and floor-load integrals (median, max).
Nothing is asserted. The load average is printed before and after (the VM is shared).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

import numba as nb
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import gymnasium as gym  # noqa: E402

import magnav_gym  # noqa: E402,F401 - registers the ids
from magnav_gym.controllers.lumen_modes import LumenMode1  # noqa: E402
from magnav_gym.controllers.lumen_mppi import DEFAULTS, LumenMPPI  # noqa: E402
from magnav_gym.physics import lumen_plant as LP  # noqa: E402


class Case:
    def __init__(self, env_id: str, label: str, warmup: int, **kw):
        self.label, self.kw = label, kw
        self.env = gym.make(env_id)
        self.pol = LumenMode1(self.env) if label == "env.step" else LumenMPPI(self.env, **kw)
        self.obs, _ = self.env.reset(seed=0)
        self.state = None
        self.run(warmup)

    def run(self, frames: int) -> tuple[float, float]:
        """(wall, process CPU) seconds spent in predict (MPPI cases) or in env.step (the baseline) over
        ``frames`` steps."""
        wall = cpu = 0.0
        for _ in range(frames):
            t0, c0 = time.perf_counter(), time.process_time()
            a, self.state = self.pol.predict(self.obs, self.state)
            t1, c1 = time.perf_counter(), time.process_time()
            self.obs, _, te, tr, _ = self.env.step(a)
            t2, c2 = time.perf_counter(), time.process_time()
            if self.label == "env.step":
                wall, cpu = wall + t2 - t1, cpu + c2 - c1
            else:
                wall, cpu = wall + t1 - t0, cpu + c1 - c0
            if te or tr:
                self.obs, _ = self.env.reset(seed=0)
                self.state = None
        return wall, cpu


def _fmt(xs):
    return f"{statistics.median(xs):8.3f} ({min(xs):.3f}-{max(xs):.3f})"


def accuracy(factors=(1, 2, 4, 8)) -> None:
    print("\nplanner model vs the env, one frame from the env's state (LumenMode1 episodes, seed 1, 200 frames)")
    print(f"{'env':22s} {'f':>2s} {'substeps':>8s} {'MO pos um median / max':>24s} "
          f"{'e2_int rel median / max':>24s} {'N2_int rel median / max':>24s}")
    for env_id in ("MagNav-Lumen-Arc-v0", "MagNav-Lumen-v0"):
        env = gym.make(env_id)
        c = env.unwrapped.core
        obs, _ = env.reset(seed=1)
        pol, st = LumenMode1(env), None
        err = {f: [] for f in factors}
        for _ in range(200):
            a, st = pol.predict(obs, st)
            s0 = c.state.copy()
            cmd = np.clip(np.asarray(a, dtype=np.float64).reshape(1, 4), -1, 1) * c.range
            obs, _, te, tr, _ = env.step(a)
            if te or tr:
                break
            b = c.plant_lumen
            for f in factors:
                s, dg = s0.copy(), np.zeros_like(c.diag)
                n_sub = max(1, int(round(c.substeps / f)))
                h = c.substep if f == 1 else c.period / n_sub
                LP._lumen_serial(s, cmd, c.packed, c.lpacked, c.ref, c.tables[0], c.tables[1], b.points,
                                 b.tangents, b.n_points, b.half_width, dg, n_sub, h)
                d0 = c.diag[0]
                err[f].append((np.hypot(*(s[0, :2] - c.state[0, :2])) * 1e6,
                               abs(dg[0, LP.D_E2_INT] - d0[LP.D_E2_INT]) / max(d0[LP.D_E2_INT], 1e-30),
                               abs(dg[0, LP.D_N2_INT] - d0[LP.D_N2_INT]) / max(d0[LP.D_N2_INT], 1e-30)))
        for f in factors:
            e = np.array(err[f])
            med, mx = np.median(e, axis=0), e.max(axis=0)
            print(f"{env_id:22s} {f:2d} {max(1, int(round(c.substeps / f))):8d} {med[0]:11.2f} / {mx[0]:10.2f} "
                  f"{med[1]:11.2e} / {mx[1]:10.2e} {med[2]:11.2e} / {mx[2]:10.2e}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="MagNav-Lumen-v0")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--frames", type=int, default=10, help="control steps per case and round")
    ap.add_argument("--quick", action="store_true", help="2 rounds of 3 frames, fewer cases")
    ap.add_argument("--accuracy", action="store_true")
    a = ap.parse_args(argv)
    if a.quick:
        a.rounds, a.frames = 2, 3
    if a.rounds < 1 or a.frames < 1:
        raise SystemExit("--rounds and --frames must be >= 1")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, numba threads "
          f"{nb.get_num_threads()}, load average {os.getloadavg()}")
    d = DEFAULTS
    grid = [(64, 10), (128, 10), (256, 10), (128, 20), (256, 20)] if not a.quick else [(128, 10)]
    cases = [Case(a.env, "env.step", 5)]
    for K, H in grid:
        tag = " (defaults)" if (K, H) == (d["samples"], d["horizon"]) else ""
        cases.append(Case(a.env, f"K={K} H={H} f={d['substep_factor']} serial{tag}", 5, samples=K, horizon=H))
    K0, H0 = d["samples"], d["horizon"]
    cases.append(Case(a.env, f"K={K0} H={H0} f=1 serial (the env's substeps)", 5, samples=K0, horizon=H0,
                      substep_factor=1))
    cases.append(Case(a.env, f"K={K0} H={H0} f={d['substep_factor']} threaded", 5, samples=K0, horizon=H0,
                      threaded=True))
    period_ms = 1000.0 * cases[0].env.unwrapped.period
    ms = {c.label: [] for c in cases}
    cpu = {c.label: [] for c in cases}
    for _ in range(a.rounds):
        for c in cases:
            w, p = c.run(a.frames)
            ms[c.label].append(1e3 * w / a.frames)
            cpu[c.label].append(1e3 * p / a.frames)
    base = ms["env.step"]
    print(f"\n{a.env}: {a.rounds} rounds x {a.frames} control steps per case; budget {period_ms:.1f} ms per step "
          "(30 Hz); cpu = process CPU time (both threads for the threaded case)")
    print(f"{'case':44s} {'wall ms/step med (min-max)':>26s} {'cpu ms/step':>24s} {'wall x budget':>24s} "
          f"{'cpu x budget':>24s} {'wall x env.step':>26s} {'cpu x env.step':>24s}")
    for c in cases:
        xs, cs = ms[c.label], cpu[c.label]
        row = f"{c.label:44s} {_fmt(xs):>26s} {_fmt(cs):>24s}"
        if c.label != "env.step":
            row += (f" {_fmt([x / period_ms for x in xs]):>24s} {_fmt([x / period_ms for x in cs]):>24s} "
                    f"{_fmt([x / b for x, b in zip(xs, base)]):>26s} "
                    f"{_fmt([x / b for x, b in zip(cs, cpu['env.step'])]):>24s}")
        print(row)
    print(f"\nload average after: {os.getloadavg()}")
    if a.accuracy:
        accuracy()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
