"""Speed of the paper's controllers and of the Monte Carlo campaign (prints figures; asserts nothing).

    python benchmarks/bench_controllers.py            # MC campaign 3 x 500 episodes + per-call times
    python benchmarks/bench_controllers.py --quick    # 3 x 50 episodes
    python benchmarks/bench_controllers.py --reproduce  # also time a full `magnav reproduce`

Per-call times are for ``policy.predict`` on a batch of N observations (N = 1 and N = 500), after a
warm-up call (numba compile / cache load excluded). The campaign time is wall time of
``rollout`` for every mode on the same 500 seeds, the way ``magnav reproduce`` runs it.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time

import numpy as np


def per_call(name: str, n: int, repeats: int = 200) -> float:
    from magnav_gym.controllers import make_policy
    from magnav_gym.envs.vector_env import MagNavVectorEnv

    pol = make_policy(name)
    venv = MagNavVectorEnv(n)
    obs, _ = venv.reset(seed=0, options=pol.reset_options())
    a, st = pol.predict(obs, None, np.ones(n, bool))
    for _ in range(20):  # move the plant so the estimator and the solver see real data
        obs, *_ = venv.step(a)
        a, st = pol.predict(obs, st, None)
    t0 = time.perf_counter()
    for _ in range(repeats):
        a, st = pol.predict(obs, st, None)
    return (time.perf_counter() - t0) / repeats


def campaign(trials: int) -> dict[str, float]:
    from magnav_gym.controllers import make_policy
    from magnav_gym.experiments.rollout import rollout, trial_seeds

    seeds = trial_seeds(7, trials)
    rollout(make_policy("mode3"), {"scenario": {"horizon": 0.2}}, seeds[:2])  # warm-up (compile/cache)
    out = {}
    for mode in ("mode1", "mode2", "mode3"):
        t0 = time.perf_counter()
        rollout(make_policy(mode), None, seeds)
        out[mode] = time.perf_counter() - t0
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--reproduce", action="store_true", help="also time a full magnav reproduce")
    args = ap.parse_args(argv)
    trials = 50 if args.quick else 500
    rows = []
    for mode in ("mode1", "mode2", "mode3"):
        for n in (1, 500):
            dt = per_call(mode, n, 50 if args.quick else 200)
            rows.append((f"{mode} predict, batch of {n}", f"{dt * 1e6:,.0f}", "us per call",
                         f"{dt / n * 1e6:.2f} us per env"))
    camp = campaign(trials)
    total = sum(camp.values())
    for mode, dt in camp.items():
        rows.append((f"Monte Carlo {mode}, {trials} episodes of 12 s", f"{dt:.1f}", "s", ""))
    rows.append((f"Monte Carlo campaign, {3 * trials} episodes", f"{total:.1f}", "s",
                 "target <= 120 s for 1500" if trials == 500 else f"x{1500 / (3 * trials):.0f} for 1500"))
    if args.reproduce:
        from magnav_gym.experiments.reproduce import reproduce

        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            reproduce(f"{d}/r", progress=False, quiet=True)
            rows.append(("magnav reproduce (full)", f"{time.perf_counter() - t0:.0f}", "s", "target <= 600 s"))
    import numba

    print(f"machine: {platform.platform()}, {platform.processor() or 'cpu'}, python {sys.version.split()[0]}, "
          f"numpy {np.__version__}, numba {numba.__version__}, numba threads {numba.get_num_threads()}")
    print("\n| what | figure | unit | note |\n|---|---:|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
