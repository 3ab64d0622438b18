"""The Ray backend against the local one on the same Monte Carlo campaign, side by side in one run (a
benchmark, not a test): throughput of each, their ratio (goal: Ray >= 0.8x local at 2 CPUs), Ray's
per-task scheduling overhead, and what a 64-core cluster would take for 1e6 Monte Carlo episodes and for
5 seeds x 3 recipes of training, from the measured costs.

    python benchmarks/bench_ray.py [--episodes 3000] [--chunk 250] [--repeats 2]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path


def campaign_units(episodes: int, chunk: int) -> list[dict]:
    from magnav_gym.config import make_config, to_dict
    from magnav_gym.experiments.rollout import trial_seeds
    from magnav_gym.experiments.units import chunks

    cfg = to_dict(make_config())
    seeds = trial_seeds(7, episodes)
    return [{"policy": {"kind": "scripted", "name": m}, "config": cfg, "seeds": c, "first": k}
            for m in ("mode1", "mode2", "mode3") for k, c in enumerate(chunks(seeds, chunk))]


def run(backend, units) -> float:
    from magnav_gym.experiments.units import rollout_unit

    t = time.perf_counter()
    n = sum(len(r["Er"]) for _, r in backend.map(rollout_unit, units))
    dt = time.perf_counter() - t
    assert n == sum(len(u["seeds"]) for u in units)
    return dt


def _noop(x):
    return x


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3000, help="episodes per mode")
    ap.add_argument("--chunk", type=int, default=250, help="episodes per unit")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args(argv)
    import ray

    from magnav_gym.experiments.execution import LocalBackend, RayBackend

    units = campaign_units(args.episodes, args.chunk)
    episodes = 3 * args.episodes
    local = LocalBackend()
    run(local, units[:3])  # warm the numba cache in this process
    t0 = time.perf_counter()
    rb = RayBackend(num_cpus=2)
    t_init = time.perf_counter() - t0
    run(rb, units[: 2 * 3])  # warm the workers
    rows = {"local": [], "ray": []}
    for _ in range(args.repeats):  # interleaved rounds
        rows["local"].append(run(local, units))
        rows["ray"].append(run(rb, units))
    noop = ray.remote(num_cpus=1)(_noop)
    t = time.perf_counter()
    ray.get([noop.remote(i) for i in range(200)])
    per_task = (time.perf_counter() - t) / 200
    rb.shutdown()
    loc, ry = statistics.median(rows["local"]), statistics.median(rows["ray"])
    per_episode_cpu = loc / episodes  # one CPU, the local backend
    out = {
        "episodes": episodes, "units": len(units), "episodes_per_unit": args.chunk,
        "local_s": loc, "ray_s": ry, "local_episodes_per_s": episodes / loc, "ray_episodes_per_s": episodes / ry,
        "ray_over_local": loc / ry, "ray_init_s": t_init, "ray_task_overhead_ms": per_task * 1e3,
        "per_episode_cpu_ms": per_episode_cpu * 1e3,
        "estimate_1e6_episodes_64_cores_min": 1e6 * per_episode_cpu / 64 / 60,
    }
    train = []
    for name in ("ppo", "sac"):
        rec = Path(__file__).resolve().parent.parent / "agents" / "policies" / name / "recipe.json"
        if rec.is_file():
            walls = json.loads(rec.read_text())["training"]["wall_seconds_per_seed"].values()
            train.append(statistics.median(walls))
    if train:
        # 5 seeds x 3 recipes = 15 single-core trainings: in parallel on 64 cores, the longest one bounds it
        out["estimate_5_seeds_x_3_recipes_64_cores_min"] = max(train) / 60
        out["training_wall_per_seed_min"] = [w / 60 for w in train]
    print("| what | figure |\n|---|---|")
    for k, v in out.items():
        print(f"| {k} | {v:,.4g} |" if isinstance(v, float) else f"| {k} | {v} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
