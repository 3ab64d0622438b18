"""Speed of MagNav-Lumen side by side with MuJoCo's HalfCheetah-v5, in one process (issue 23's acceptance:
single env >= 1x HalfCheetah-v5's steps/s; 1024 batched envs >= 100 000 env-steps/s).

Run:  python benchmarks/bench_lumen_env.py            (full, a few minutes; records mode-1 actions first)
      python benchmarks/bench_lumen_env.py --quick    (smoke test, < 1 min after compilation)

Method (as benchmarks/bench_env.py): every env runs in this process; actions are prepared outside the timed
loops; resets (the single env's ``reset()`` at an episode end, the vector env's autoreset) count in the loop
time (not the vector env's reset of all envs when its recorded stream restarts). After a warm-up each figure is repeated and the repeats are interleaved across the benchmarks (round r of
every benchmark, then round r + 1) so that a noisy shared machine slows them alike; the median and min-max are
printed and the ratios to HalfCheetah-v5 are formed per round.

Two action streams, since an episode's length decides how much of the time goes to resets (a reset draws a new
lumen):

* ``random``: uniform random actions (bench_env's stream). The magnet jumps across its travel every frame,
  the MO is lost within a few dozen frames, so resets dominate.
* ``mode1``: the actions the path-following baseline (``controllers.lumen_modes.LumenMode1``) chose, recorded
  once before the timing from the same seeds and replayed (the env is deterministic given seed and actions, so
  the replay is the baseline's trajectory: episodes end by success or at the horizon, as a trained policy's
  would). The recording's episode ends are checked against the replay's.

"per CPU-second" divides each figure by the process's CPU time per wall second in that repeat (both threads
of the threaded plant count): what the loop would do with the CPU it used to itself, a guide on a machine where
other jobs take most of the two cores (cpu/wall well below 1), not a measured throughput.

The 1024-env mode-1 stream runs twice: on MagNav-Lumen-v0's drawn lumens and on one fixed lumen given in the
config (``FIXED_LUMEN``: no lumen draw at a reset), which shows the step without the draw's cost.

HalfCheetah-v5 runs with random actions (its episodes always last 1000 steps). The per-stage profile times one
batched step of the 1024-env vector env on the mode-1 stream, split into the plant kernel
(``lumen_plant.advance``), the feature kernel (``LumenObserver.compute``), the resets, the rest of
``LumenCore.step`` (numpy bookkeeping) and the vector env's own layer. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(__file__))

from bench_env import Bench, load_average, machine_info, single_env_bench, summary  # noqa: E402

SINGLE_TARGET = 1.0  # x HalfCheetah-v5 steps/s
VECTOR_TARGET = 100_000.0  # env-steps/s at 1024 envs
N_VEC = 1024
IDS = ("MagNav-Lumen-v0", "MagNav-Lumen-Branch-v0")


class _Shim:
    """What LumenMode1 reads of an env, for the vector env (its core's layout, config and period)."""

    def __init__(self, core):
        self.layout, self.config, self.period = core.layout, core.config, core.period


def record_mode1_single(env_id: str, steps: int, seed: int):
    """(actions (steps, 4), done flags (steps,)) of LumenMode1 on ``gym.make(env_id)`` reset with ``seed`` and
    then unseeded at every episode end."""
    import gymnasium as gym

    from magnav_gym.controllers.lumen_modes import LumenMode1

    env = gym.make(env_id)
    pol = LumenMode1(env)
    obs, _ = env.reset(seed=seed)
    state, start = None, np.ones(1, dtype=bool)
    acts = np.zeros((steps, 4), dtype=np.float32)
    done = np.zeros(steps, dtype=bool)
    for k in range(steps):
        a, state = pol.predict(obs, state, start, True)
        acts[k] = a
        obs, _, te, tr, _ = env.step(a)
        start[:] = te or tr
        done[k] = te or tr
        if done[k]:
            obs, _ = env.reset()
    env.close()
    return acts, done


def replay_single_bench(key: str, env_id: str, steps: int, seed: int = 0):
    """A single env replaying recorded mode-1 actions; the recording restarts (reset(seed)) when it wraps."""
    import gymnasium as gym

    acts, done = record_mode1_single(env_id, steps, seed)
    env = gym.make(env_id)
    env.reset(seed=seed)
    state = {"i": 0, "resets": 0, "mismatch": 0}
    alist = list(acts)

    def run(n: int) -> float:
        step, reset = env.step, env.reset
        i0 = state["i"]
        resets = mismatch = 0
        t0 = time.perf_counter()
        for j in range(i0, i0 + n):
            i = j % steps
            if i == 0 and j > 0:
                reset(seed=seed)
                resets += 1
            _, _, te, tr, _ = step(alist[i])
            ended = te or tr
            if ended != done[i]:
                mismatch += 1
            if ended:
                reset()
                resets += 1
        elapsed = time.perf_counter() - t0
        state["i"] = (i0 + n) % steps
        state["resets"] += resets
        state["mismatch"] += mismatch
        return elapsed

    b = Bench(key, f"{env_id} single env (gym.make), mode-1 actions", "steps/s", run)
    b.env_state = state  # type: ignore[attr-defined]
    b.episodes = int(done.sum())  # type: ignore[attr-defined]
    return b, env


# an S-shaped lumen given in the config (task.lumen): its kernel arrays are built once, so a reset costs no
# lumen draw; the "fixed lumen" case shows the step without the draw's cost (a reset ~0.4 ms of CPU, not ~11)
FIXED_LUMEN = {"task.lumen": {"centerline": [[-0.045, 0.0], [-0.015, 0.012], [0.015, -0.012], [0.045, 0.0]],
                              "width": 0.004}}


def make_vec(env_id: str, overrides=None):
    import gymnasium as gym

    return gym.make_vec(env_id, num_envs=N_VEC, vectorization_mode="vector_entry_point", overrides=overrides)


def record_mode1_vec(env_id: str, steps: int, seed: int, overrides=None):
    from magnav_gym.controllers.lumen_modes import LumenMode1

    venv = make_vec(env_id, overrides)
    core = venv.unwrapped.core if hasattr(venv, "unwrapped") else venv.core
    pol = LumenMode1(_Shim(core))
    obs, _ = venv.reset(seed=seed)
    state, start = None, np.ones(N_VEC, dtype=bool)
    acts = np.zeros((steps, N_VEC, 4), dtype=np.float32)
    ends = np.zeros((steps, N_VEC), dtype=bool)
    for k in range(steps):
        a, state = pol.predict(obs, state, start, True)
        acts[k] = a
        obs, _, te, tr, _ = venv.step(a)
        # NEXT_STEP autoreset: the step after an end returns the reset observation (a new episode)
        start = te | tr
        ends[k] = te | tr
    venv.close()
    return acts, ends


def vec_bench(key: str, env_id: str, stream: str, steps: int, seed: int = 0, overrides=None):
    """The native vector env at N_VEC envs on the random or the recorded mode-1 stream (steps of it, cycled).
    The mode-1 stream restarts with reset(seed) of all N_VEC envs when it wraps; that reset is not timed (the
    steady state of training has the autoresets only, which are timed)."""
    if stream == "mode1":
        acts, ends = record_mode1_vec(env_id, steps, seed, overrides)
    else:
        acts = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(steps, N_VEC, 4)).astype(np.float32)
        ends = None
    venv = make_vec(env_id, overrides)
    venv.reset(seed=seed)
    state = {"i": 0, "done": 0, "mismatch": 0, "resets": 0}

    def run(n: int) -> float:
        step, a = venv.step, acts
        i0 = state["i"]
        done = mismatch = 0
        untimed = 0.0
        t0 = time.perf_counter()
        for j in range(i0, i0 + n):
            i = j % steps
            if i == 0 and j > 0 and ends is not None:  # restart the recording: not timed (see vec_bench)
                t1 = time.perf_counter()
                venv.reset(seed=seed)
                untimed += time.perf_counter() - t1
                state["resets"] += 1
            _, _, te, tr, _ = step(a[i])
            d = te | tr
            done += int(np.count_nonzero(d))
            if ends is not None:
                mismatch += int(np.count_nonzero(d != ends[i]))
        elapsed = time.perf_counter() - t0 - untimed
        state["i"] = (i0 + n) % steps
        state["done"] += done
        state["mismatch"] += mismatch
        return elapsed

    what = f"{env_id} vector env, {N_VEC} envs, {stream} actions" + (", fixed lumen" if overrides else "")
    b = Bench(key, what, "env-steps/s", run, units_per_call=N_VEC)
    b.env_state = state  # type: ignore[attr-defined]
    b.stream = (acts, ends)  # type: ignore[attr-defined]
    return b, venv


# ------------------------------------------------------------------------------------------------ stages
class _Timer:
    def __init__(self, gate=None):
        self.t = 0.0
        self.calls = 0
        self.active = False  # set while the wrapped call runs
        self.gate = gate  # count only calls made while this timer is active

    def wrap(self, fn):
        def timed(*a, **k):
            if self.gate is not None and not self.gate.active:
                return fn(*a, **k)
            t0 = time.perf_counter()
            self.active = True
            try:
                return fn(*a, **k)
            finally:
                self.active = False
                self.t += time.perf_counter() - t0
                self.calls += 1
        return timed


def stage_profile(venv, acts, seed: int, steps: int) -> dict[str, float]:
    """ms per vector step of each stage over ``steps`` steps of the recorded stream from reset(seed) (wall
    time; "_cpu_per_wall" the process's CPU time over them per wall second)."""
    from magnav_gym.envs import lumen_core as LC

    core = venv.unwrapped.core if hasattr(venv, "unwrapped") else venv.core
    step_t = _Timer()
    timers = {"core": step_t, "plant": _Timer(step_t), "features": _Timer(step_t), "resets": _Timer()}
    obs = core.observer
    # the feature kernel's entry as the core calls it in a step (a core with _features: compute_unchecked)
    feat_name = "compute_unchecked" if hasattr(core, "_features") else "compute"
    orig_adv = LC.LP.advance
    LC.LP.advance = timers["plant"].wrap(orig_adv)
    setattr(obs, feat_name, timers["features"].wrap(getattr(obs, feat_name)))
    core.reset_env = timers["resets"].wrap(core.reset_env)
    core.step = step_t.wrap(core.step)
    try:
        venv.reset(seed=seed)
        for t in timers.values():
            t.t, t.calls = 0.0, 0
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(steps):
            venv.step(acts[i % len(acts)])
        total, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        LC.LP.advance = orig_adv
        delattr(obs, feat_name)  # back to the class's methods
        del core.reset_env, core.step
    ms = {k: 1e3 * t.t / steps for k, t in timers.items()}
    out = {"plant kernel (lumen_plant.advance)": ms["plant"],
           "feature kernel (path-frame block of the stepped envs)": ms["features"],
           "rest of LumenCore.step (actions, references, camera, rewards, flags, infos)":
               ms["core"] - ms["plant"] - ms["features"],
           "resets (LumenCore.reset_env: lumen draw, kernel arrays, first observation)": ms["resets"],
           "vector env layer (autoreset masks, infos)": 1e3 * total / steps - ms["core"] - ms["resets"],
           "total": 1e3 * total / steps}
    out["_reset_calls_per_step"] = timers["resets"].calls / steps
    out["_cpu_per_wall"] = cpu / total
    return out


# ------------------------------------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer repeats and shorter loops (smoke test)")
    ap.add_argument("--repeats", type=int, default=None, help="timed repeats per figure (default 3; quick 2)")
    ap.add_argument("--seconds", type=float, default=None, help="target seconds per repeat (default 1.5; "
                    "quick 0.3)")
    args = ap.parse_args(argv)
    quick = args.quick
    repeats = args.repeats or (2 if quick else 3)
    seconds = args.seconds or (0.3 if quick else 1.5)
    warmup = 0.05 if quick else 0.3
    single_steps = 1500 if quick else 6000  # recorded mode-1 frames per single env (cycled)
    vec_steps = 60 if quick else 750  # recorded mode-1 frames of the vector env (> the 720-frame horizon)
    t_start = time.perf_counter()

    import gymnasium as gym

    import magnav_gym  # noqa: F401

    print(f"bench_lumen_env.py ({'quick' if quick else 'full'}): {repeats} repeats x ~{seconds} s per figure; "
          f"recording the mode-1 streams ({single_steps} single-env frames, {vec_steps} vector frames) ...",
          flush=True)
    benches: list[Bench] = []
    envs = []
    b, e = single_env_bench("cheetah", "MuJoCo HalfCheetah-v5 (gym.make), random actions",
                            lambda: gym.make("HalfCheetah-v5"))
    benches.append(b)
    envs.append(e)
    for env_id in IDS:
        short = env_id.removeprefix("MagNav-").removesuffix("-v0")
        b, e = single_env_bench(f"{short}/random", f"{env_id} single env (gym.make), random actions",
                                lambda env_id=env_id: gym.make(env_id))
        benches.append(b)
        envs.append(e)
        b, e = replay_single_bench(f"{short}/mode1", env_id, single_steps)
        benches.append(b)
        envs.append(e)
    vec_random, v1 = vec_bench("vec/random", IDS[0], "random", 32)
    vec_mode1, v2 = vec_bench("vec/mode1", IDS[0], "mode1", vec_steps)
    vec_fixed, v3 = vec_bench("vec/mode1-fixed", IDS[0], "mode1", vec_steps, overrides=FIXED_LUMEN)
    benches += [vec_random, vec_mode1, vec_fixed]
    envs += [v1, v2, v3]
    for b in (vec_mode1, vec_fixed):
        b.min_calls = 1 if quick else vec_steps  # type: ignore[attr-defined]  # one whole recording
    by_key = {b.key: b for b in benches}
    t_rec = time.perf_counter() - t_start
    print(f"recorded and built in {t_rec:.0f} s; warm-up and calibration:", flush=True)
    for b in benches:
        b.calibrate(seconds, warmup)
        print(f"  {b.what}: {b.calls} calls per repeat", flush=True)
    load_before = load_average()
    for r in range(repeats):
        print(f"Round {r + 1}/{repeats}:", flush=True)
        for b in benches:
            v = b.repeat_once()
            print(f"  {b.what}: {v:,.0f} {b.unit} (cpu/wall {b.cpu_per_wall[-1]:.2f})", flush=True)
    load_after = load_average()
    acts, ends = vec_mode1.stream  # type: ignore[attr-defined]
    prof = stage_profile(v2, acts, 0, min(len(acts), 40 if quick else 300))

    cheetah = by_key["cheetah"].results
    print(f"\n## MagNav-Lumen speed ({'quick' if quick else 'full'} run, {repeats} interleaved repeats, median)\n")
    print("| what | figure | min-max | x HalfCheetah-v5 (median, min-max per round) | per CPU-second | target | "
          "verdict | notes |")
    print("|---|---:|---|---|---:|---|---|---|")
    for b in benches:
        med, lo, hi = summary(b.results)
        ratio = [x / y for x, y in zip(b.results, cheetah)]
        rmed, rlo, rhi = summary(ratio)
        st = b.env_state  # type: ignore[attr-defined]
        if b.key == "cheetah":
            target, verdict = "(anchor)", ""
        elif b.key.startswith("vec"):
            target = f">= {VECTOR_TARGET:,.0f} env-steps/s"
            verdict = "ok" if med >= VECTOR_TARGET else f"below target ({med / VECTOR_TARGET:.2f}x)"
        else:
            target = f">= {SINGLE_TARGET:g}x HalfCheetah"
            verdict = "ok" if rmed >= SINGLE_TARGET else f"below target ({rmed:.2f}x)"
        notes = []
        if "resets" in st and not b.key.startswith("vec"):
            notes.append(f"{st['resets']} resets in the timed loops")
        if "done" in st:
            notes.append(f"{st['done']} episode ends (autoreset)")
        if "mismatch" in st:
            notes.append(f"replay mismatches {st['mismatch']}")
        notes.append(f"cpu/wall {statistics.median(b.cpu_per_wall):.2f}")
        per_cpu = statistics.median(v / c for v, c in zip(b.results, b.cpu_per_wall))
        print(f"| {b.what} | {med:,.0f} {b.unit} | {lo:,.0f}-{hi:,.0f} | {rmed:.2f} ({rlo:.2f}-{rhi:.2f}) | "
              f"{per_cpu:,.0f} | {target} | {verdict} | {'; '.join(notes)} |")
    print(f"\nOne batched step of the {N_VEC}-env vector env (mode-1 stream, {IDS[0]}, its first "
          f"{min(len(acts), 40 if quick else 300)} frames), by stage ({prof['_reset_calls_per_step']:.2f} resets per "
          f"step; cpu/wall {prof['_cpu_per_wall']:.2f}):\n")
    print("| stage | ms per step | share |")
    print("|---|---:|---:|")
    for k, v in prof.items():
        if not k.startswith("_"):
            print(f"| {k} | {v:.2f} | {100 * v / prof['total']:.0f} % |")
    mi = machine_info()
    print("\nMachine: " + "; ".join(f"{k} {v}" for k, v in mi.items()))
    print(f"Load average: {load_before} before / {load_after} after the timed rounds; script wall "
          f"{time.perf_counter() - t_start:.0f} s")
    for e in envs:
        e.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
