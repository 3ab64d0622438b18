"""Stress run of every compiled kernel, meant to run under ``NUMBA_BOUNDSCHECK=1`` with an empty
``NUMBA_CACHE_DIR`` (numba's on-disk cache does not key on the bounds-check flag, so a warm cache would
load kernels compiled without the checks). ``tests/test_kernel_safety.py`` runs it that way.

It drives the single env, the small-batch and the large-batch (threaded) vector paths and the scripted
controllers through resets with and without options, continued streams, autoreset, long episodes,
several plant models, and random and bang-bang actions. Any out-of-bounds index raises ``IndexError``
(non-zero exit). Prints one line per case and the total env-steps.

    NUMBA_BOUNDSCHECK=1 NUMBA_CACHE_DIR=$(mktemp -d) python tests/stress_kernels.py --steps 100000
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from magnav_gym.controllers import make_policy
from magnav_gym.envs.magnav_env import MagNavEnv
from magnav_gym.envs.vector_env import MagNavVectorEnv

VARIANTS = {  # plant models: every runtime switch of the kernel at least once
    "P default": {},
    "P lag drive, latency, delays, encoders": {"plant.drive.model": "lag", "plant.sensor.latency_frames": 1,
                                               "plant.sensor.processing_delay": 0.012,
                                               "plant.drive.setpoint_bandwidth": 3.0,
                                               "plant.sensor.encoder_resolution_x": 1e-5,
                                               "plant.sensor.encoder_resolution_theta": 1e-3},
    "R kelvin-voigt, schiller-naumann": {"profile": "R", "plant.contact.model": "kelvin_voigt"},
    "P shear-thinning, long horizon, incremental, delays": {
        "plant.fluid.shear_thinning": True, "scenario.horizon": 40.0, "action.mode": "incremental",
        "plant.sensor.processing_delay": 0.03, "plant.drive.setpoint_bandwidth": 10.0},
    "P families, relative frame, history, random latency": {
        "scenario": "train_mix", "observation.frame": "relative", "observation.history_frames": [1, 2, 5],
        "observation.preview_frames": [3, 30], "reward.lost_weight": 1.0,
        "randomization.perturbations": [{"param": "sensor.latency_frames", "mode": "absolute",
                                         "distribution": "uniform", "loc": 1.5, "sigma": 2.0, "minimum": 0,
                                         "maximum": 3}]},
    "P held-out families": {"scenario.kind": "family", "scenario.families": ["chirp", "transit", "triangle"]},
    "P residual mode3, relative frame, linear tracking": {
        "scenario": "train_mix", "action.mode": "incremental", "action.residual": "mode3",
        "observation.frame": "relative", "observation.history_frames": [1, 4], "reward.tracking_power": 1.0,
        "termination.initial_theta": 1.4},
}


def _actions(rng, kind: str, shape) -> np.ndarray:
    if kind == "bang":
        return rng.choice((-1.0, 1.0), size=shape)
    if kind == "wild":  # out of range: clipped by the env
        return rng.uniform(-5.0, 5.0, size=shape)
    return rng.uniform(-1.0, 1.0, size=shape)


def single_env(overrides: dict, steps: int, rng) -> int:
    over = dict(overrides)
    prof, scen = over.pop("profile", None), over.pop("scenario", None)
    env = MagNavEnv(profile=prof, scenario=scen, overrides=over)
    env.reset(seed=int(rng.integers(1 << 31)))
    kinds = ("random", "bang", "wild", "zero")
    n = 0
    while n < steps:
        kind = kinds[n // 97 % len(kinds)]
        a = np.zeros(2) if kind == "zero" else _actions(rng, kind, 2)
        _, _, term, trunc, _ = env.step(a)
        n += 1
        if term or trunc or rng.random() < 0.004:  # episode ends and resets mid-episode
            choice = rng.integers(4)
            if choice == 0:
                env.reset()
            elif choice == 1:
                env.reset(seed=int(rng.integers(1 << 31)))
            elif choice == 2:
                env.reset(options={"x0": float(rng.uniform(-0.05, 0.05)), "theta0": float(rng.uniform(-1.5, 1.5))})
            else:
                env.reset(options={"x_m0": float(rng.uniform(-0.05, 0.05))})
    return n


def vector_env(overrides: dict, n_envs: int, steps: int, rng) -> int:
    over = dict(overrides)
    prof, scen = over.pop("profile", None), over.pop("scenario", None)
    venv = MagNavVectorEnv(n_envs, profile=prof, scenario=scen, overrides=over)
    venv.reset(seed=int(rng.integers(1 << 31)))
    n = 0
    while n < steps:
        venv.step(_actions(rng, ("random", "bang", "wild")[n // 50 % 3], (n_envs, 2)))
        n += n_envs
        if rng.random() < 0.01:  # partial resets with and without options
            mask = rng.random(n_envs) < 0.3
            opts = {"reset_mask": mask}
            if rng.random() < 0.5:
                opts["x0"] = float(rng.uniform(-0.04, 0.04))
            venv.reset(options=opts)
    return n


def controllers(overrides: dict, n_envs: int, episodes: int, rng) -> int:
    over = dict(overrides)
    prof = over.pop("profile", None)
    n = 0
    for name in ("mode1", "mode2", "mode3"):
        venv = MagNavVectorEnv(n_envs, profile=prof, overrides=over)
        pol = make_policy(name, venv.config)
        for _ in range(episodes):
            obs, _ = venv.reset(seed=int(rng.integers(1 << 31)), options=pol.reset_options())
            state, start = None, np.ones(n_envs, dtype=bool)
            for _ in range(venv.core.max_frames):
                a, state = pol.predict(obs, state, start)
                start[:] = False
                obs, _, term, trunc, _ = venv.step(a)
                n += n_envs
                if (term | trunc).all():
                    break
    return n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000, help="env-steps in all (split over the cases)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    per = max(args.steps // (3 * len(VARIANTS) + 1), 100)
    total = 0
    t0 = time.perf_counter()
    for name, over in VARIANTS.items():
        for label, fn in (("single", lambda: single_env(over, per, rng)),
                          ("vector 5", lambda: vector_env(over, 5, per, rng)),
                          ("vector 70", lambda: vector_env(over, 70, per, rng))):
            k = fn()
            total += k
            print(f"{name:45s} {label:10s} {k:7d} env-steps", flush=True)
    k = controllers({}, 4, 1, rng)
    total += k
    print(f"{'P default':45s} {'modes 1-3':10s} {k:7d} env-steps", flush=True)
    print(f"total {total} env-steps in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
