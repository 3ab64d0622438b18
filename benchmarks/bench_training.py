"""Where training time goes, and how long each shipped recipe took to beat mode 3 (a benchmark, not a test).

    python benchmarks/bench_training.py                 # both parts
    python benchmarks/bench_training.py --curves-only   # only the time-to-beat table (reads files, fast)

Part 1, time to beat the baseline: for every training seed of every shipped recipe
(``agents/policies/<name>/seeds/seed<k>/curve.csv``, written during training), the first training-time
evaluation at which the policy's mean Er AND mean NMax on the Monte Carlo task (16 episodes, seeds
never used by the benchmark) are below mode 3's on the same episodes, as env steps and wall seconds.

Part 2, cost split on this machine, measured in this process: the batched env alone; SB3 SAC's collection
(``gradient_steps=0``) and its cost per gradient step for several batch sizes, network widths and torch
threads; PPO's rollout and update phases. From these it prints the env-steps/s each SAC setting can reach.
"""

from __future__ import annotations

import argparse
import csv
import json
import time

import numpy as np


def time_to_beat() -> list[dict]:
    from magnav_gym.experiments.benchmark import shipped_recipes

    rows = []
    for name, folder in shipped_recipes(None).items():
        rec = json.loads((folder / "recipe.json").read_text())
        for s in rec["seeds"]:
            f = folder / "seeds" / f"seed{s}" / "curve.csv"
            data = list(csv.DictReader(open(f)))
            hit = next((r for r in data if float(r["mc_Er"]) < float(r["mc_mode3_Er"])
                        and float(r["mc_NMax"]) < float(r["mc_mode3_NMax"])), None)
            wall = json.loads((f.parent / "train.json").read_text())["wall_seconds_this_run"]
            rows.append({"recipe": name, "seed": s, "shipped": s == rec["shipped_seed"],
                         "steps": float(hit["step"]) if hit else None, "wall_s": float(hit["wall_s"]) if hit else None,
                         "total_wall_s": wall})
    return rows


def _timeit(fn, repeats=3):
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def cost_split(quick: bool) -> list[tuple[str, str]]:
    import torch
    from stable_baselines3 import PPO, SAC

    from magnav_agents.factory import make_vec_env
    from magnav_gym.config import make_config
    from magnav_gym.experiments.benchmark import config_root

    out = []
    cfg = make_config(config_root() / "env" / "train_general.yaml")
    env = make_vec_env(32, seed=0, config=cfg, normalize={"norm_reward": False}, gamma=0.98)
    acts = np.random.default_rng(0).uniform(-1, 1, (100, 32, 2))
    env.reset()

    def steps():
        for a in acts:
            env.step(a)
    dt = _timeit(steps)
    out.append(("batched env + VecNormalize alone, 32 envs", f"{100 * 32 / dt:,.0f} env-steps/s"))
    for threads in (1, 2):
        torch.set_num_threads(threads)
        for net in ((64, 128) if quick else (64, 128, 256)):
            for bs in ((256,) if quick else (256, 1024)):
                m = SAC("MlpPolicy", env, train_freq=1, gradient_steps=1, batch_size=bs, learning_starts=500,
                        policy_kwargs={"net_arch": [net, net]}, device="cpu", seed=0)
                m.learn(1000)
                per = _timeit(lambda: m.train(gradient_steps=20, batch_size=bs), 2) / 20
                out.append((f"SAC gradient step, batch {bs}, net {net}x{net}, {threads} torch thread(s)",
                            f"{per * 1e3:.1f} ms"))
    torch.set_num_threads(1)
    m = SAC("MlpPolicy", env, train_freq=1, gradient_steps=0, learning_starts=0,
            policy_kwargs={"net_arch": [128, 128]}, device="cpu", seed=0)
    dt = _timeit(lambda: m.learn(32 * 100, reset_num_timesteps=False), 2)
    coll = 32 * 100 / dt
    out.append(("SAC collection only (32 envs, net 128x128, 1 thread)", f"{coll:,.0f} env-steps/s"))
    m = SAC("MlpPolicy", env, train_freq=1, gradient_steps=1, batch_size=256, learning_starts=500,
            policy_kwargs={"net_arch": [128, 128]}, device="cpu", seed=0)
    m.learn(1000)
    upd = _timeit(lambda: m.train(gradient_steps=20, batch_size=256), 2) / 20
    for n_envs, gs in ((4, 4), (16, 2), (32, 1)):
        # per vec step: n_envs transitions, gs updates (train_freq 1)
        rate = n_envs / (n_envs / coll + gs * upd)
        out.append((f"SAC estimate: {n_envs} envs, train_freq 1, gradient_steps {gs} (UTD {gs / n_envs:.3f})",
                    f"{rate:,.0f} env-steps/s"))
    ppo = PPO("MlpPolicy", env, n_steps=256, batch_size=2048, n_epochs=10, device="cpu", seed=0,
              policy_kwargs={"net_arch": [128, 128]})
    t = time.perf_counter()
    ppo.learn(32 * 256 * 2)
    total = time.perf_counter() - t
    t = time.perf_counter()
    ppo.train()
    upd = time.perf_counter() - t
    out.append(("PPO (shipped hyperparameters), 2 rollouts of 8192 steps", f"{32 * 256 * 2 / total:,.0f} env-steps/s; "
                f"one update phase {upd:.2f} s = {2 * upd / total * 100:.0f} % of the time"))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--curves-only", action="store_true")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    rows = time_to_beat()
    print("| recipe | seed | first beats mode 3 on the Monte Carlo task (Er and NMax) | wall time then | "
          "wall time of the whole run |")
    print("|---|---|---|---|---|")
    for r in rows:
        hit = f"{r['steps']:,.0f} env steps" if r["steps"] else "never"
        wall = f"{r['wall_s'] / 60:.1f} min" if r["wall_s"] else "-"
        print(f"| {r['recipe']} | {r['seed']}{' (shipped)' if r['shipped'] else ''} | {hit} | {wall} | "
              f"{r['total_wall_s'] / 60:.1f} min |")
    if not args.curves_only:
        print("\n| what | figure |\n|---|---|")
        for what, fig in cost_split(args.quick):
            print(f"| {what} | {fig} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
