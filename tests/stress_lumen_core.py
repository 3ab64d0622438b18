"""Stress run of MagNav-Lumen's batched core kernels (envs/lumen_core.py: ``_pre_step``, ``_post_step``, with the
plant and the feature kernel they feed), meant to run under ``NUMBA_BOUNDSCHECK=1`` with an empty
``NUMBA_CACHE_DIR`` (a warm cache would load kernels compiled without the checks); tests/test_lumen_core.py runs
it that way. Any out-of-bounds index raises ``IndexError`` (non-zero exit).

It steps batches of 1, 5 and 70 envs (serial and threaded plant) of every registered id with camera latency 0
and 3 frames, absolute and incremental actions, random, out-of-range and held actions (held long enough for
every env to use up its 512-frame camera-noise block and draw the next, which ``_post_step`` reads without a
check of its own), non-finite states injected into some envs (their rows skipped, a subset observed), and
resets of single envs between steps.

    NUMBA_BOUNDSCHECK=1 NUMBA_CACHE_DIR=$(mktemp -d) python tests/stress_lumen_core.py --frames 600
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from magnav_gym.envs.lumen_config import make_lumen_config
from magnav_gym.envs.lumen_core import NOISE_BLOCK, LumenCore
from magnav_gym.physics import lumen_plant as LP

TASKS = ("arc", "sbend", "branch", "straight", "smooth")


def _config(task: str, latency: int, mode: str):
    path = Path(__file__).resolve().parents[1] / "configs" / "lumen_tasks" / f"{task}.yaml"
    return make_lumen_config(str(path), {"plant.sensor.latency_frames": latency, "action.mode": mode})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=600)
    frames = max(ap.parse_args(argv).frames, NOISE_BLOCK + 60)  # envs reset in the first 40 run out
    rng = np.random.default_rng(0)
    steps = refills = 0
    for k, (n, latency, mode) in enumerate(((1, 0, "absolute"), (5, 3, "incremental"), (70, 3, "absolute"))):
        core = LumenCore(_config(TASKS[k % len(TASKS)], latency, mode), n)
        for i in range(n):
            core.reset_env(i, 100 * k + i)
        for f in range(frames):
            if f < 40:  # random and out-of-range actions: MOs lost, envs reset
                act = rng.uniform(-1.5, 1.5, (n, 4))
            else:  # hold the magnet: episodes run to the horizon, the noise blocks run out
                act = np.clip(core.command / core.range, -1.0, 1.0)
            if f in (10, 300):
                core.state[rng.integers(n), LP.S_Z_DOT] = np.nan
            before = core._npos.copy()
            _, _, te, tr, _ = core.step(act)
            refills += int(np.count_nonzero(core._npos < before))
            steps += 1
            for i in np.flatnonzero(te | (tr & (rng.random(n) < 0.5))):
                core.reset_env(int(i), int(rng.integers(1 << 30)))
            if not (np.isfinite(core.last_obs).all() and core._npos.max() <= NOISE_BLOCK):
                print("non-finite observation or noise position past its block", n, f)
                return 1
    if refills == 0:
        print("no camera-noise block ran out: raise --frames")
        return 1
    print(f"total {steps} batched steps, {refills} noise-block refills, in bounds")
    return 0


if __name__ == "__main__":
    sys.exit(main())
