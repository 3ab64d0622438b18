"""Speed of MagNav-v0 side by side with Gymnasium's Pendulum-v1 and MuJoCo's HalfCheetah-v5.

Run:  python benchmarks/bench_env.py            (full, a few minutes)
      python benchmarks/bench_env.py --quick    (smoke test, < 1 min)

Prints figures as it goes and a Markdown table at the end (paste into a README). Nothing is asserted: the
targets (MagNav-v0 >= 2x HalfCheetah-v5 steps/s, vector env >= 200 000 env-steps/s) are printed next to the
measurements with "ok" / "below target".

Method: all envs run in this one process. Random actions are pre-sampled outside the timed loop
(``Box.sample`` costs ~20 us, more than some of the steps measured). Each env is stepped with
``env.step(a)`` and ``env.reset()`` when terminated or truncated; resets count in the loop time, as a user
would experience them.
After a warm-up, each throughput figure is repeated (3x by default) and the repeats are interleaved across
the benchmarks (round r of every benchmark, then round r + 1), so that slow phases of a noisy machine hit
all of them alike; the median and the spread (min-max) are printed, and ratios are formed per round.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

HALF_CHEETAH_TARGET = 2.0  # MagNav-v0 steps/s >= 2x HalfCheetah-v5
VECTOR_TARGET = 200_000.0  # env-steps/s of the 1024-env native vector env
N_VEC = 1024
ACTION_POOL = 1024  # pre-sampled actions per single env, cycled


# ------------------------------------------------------------------------------------------------ helpers
def fmt_rate(v: float) -> str:
    return f"{v:,.0f}"


def fmt_num(v: float, digits: int = 3) -> str:
    if v == 0 or not np.isfinite(v):
        return str(v)
    mag = abs(v)
    if mag >= 1000:
        return f"{v:,.0f}"
    if mag >= 100:
        return f"{v:.0f}"
    if mag >= 10:
        return f"{v:.1f}"
    if mag >= 1:
        return f"{v:.2f}"
    return f"{v:.{digits}g}"


@dataclass
class Bench:
    """One throughput benchmark: ``run(n)`` performs n calls and returns the elapsed wall time (s).

    ``units_per_call`` turns calls into the reported unit (e.g. 1024 env-steps per vector step); ``convert``
    maps (elapsed seconds, calls) to the reported figure (default: units per second).
    """

    key: str
    what: str
    unit: str
    run: Callable[[int], float]
    units_per_call: float = 1.0
    convert: Callable[[float, int], float] | None = None
    extra: dict[str, Callable[[float, int], float]] = field(default_factory=dict)
    calls: int = 0
    results: list[float] = field(default_factory=list)
    cpu_per_wall: list[float] = field(default_factory=list)
    extra_results: dict[str, list[float]] = field(default_factory=dict)

    def figure(self, elapsed: float, calls: int) -> float:
        if self.convert is not None:
            return self.convert(elapsed, calls)
        return calls * self.units_per_call / elapsed

    def calibrate(self, target_seconds: float, warmup_seconds: float) -> None:
        """Warm up (compile, caches, first resets) and choose the call count for ~target_seconds."""
        self.run(1)  # first call: compile / lazy init; not used for calibration
        n, elapsed = 1, self.run(1)
        while elapsed < warmup_seconds:
            n = max(n * 2, min(n * 64, int(n * warmup_seconds / max(elapsed, 1e-6) * 1.2)))
            elapsed = self.run(n)
        self.calls = max(1, getattr(self, "min_calls", 1), int(round(n * target_seconds / elapsed)))

    def repeat_once(self) -> float:
        c0 = time.process_time()
        elapsed = self.run(self.calls)
        self.cpu_per_wall.append((time.process_time() - c0) / elapsed)
        v = self.figure(elapsed, self.calls)
        self.results.append(v)
        for name, fn in self.extra.items():
            self.extra_results.setdefault(name, []).append(fn(elapsed, self.calls))
        return v


def summary(values: list[float]) -> tuple[float, float, float]:
    return statistics.median(values), min(values), max(values)


def spread_text(values: list[float], fmt: Callable[[float], str] = fmt_num) -> str:
    med, lo, hi = summary(values)
    pct = 100.0 * (hi - lo) / med if med else float("nan")
    return f"{fmt(med)} (min-max {fmt(lo)}-{fmt(hi)}, {pct:.0f} %, n={len(values)})"


def cpu_jiffies() -> tuple[int, int] | None:
    """(total, steal) jiffies of all CPUs from /proc/stat, or None off Linux."""
    try:
        with open("/proc/stat") as fh:
            v = [int(x) for x in fh.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    return sum(v[:8]), (v[7] if len(v) > 7 else 0)


def load_average() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


# ------------------------------------------------------------------------------------------------ envs
def single_env_bench(key: str, what: str, make: Callable[[], object], seed: int = 0) -> tuple[Bench, object]:
    env = make()
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(ACTION_POOL)]
    state = {"i": 0, "resets": 0}

    def run(n: int) -> float:
        step, reset, acts = env.step, env.reset, actions
        i0 = state["i"]
        resets = 0
        t0 = time.perf_counter()
        for i in range(i0, i0 + n):
            _, _, terminated, truncated, _ = step(acts[i % ACTION_POOL])
            if terminated or truncated:
                reset()
                resets += 1
        elapsed = time.perf_counter() - t0
        state["i"] = (i0 + n) % ACTION_POOL
        state["resets"] += resets
        return elapsed

    b = Bench(key, what, "steps/s", run)
    b.env_state = state  # type: ignore[attr-defined]
    return b, env


def vector_env_bench(quick: bool) -> tuple[Bench, object]:
    import gymnasium as gym

    import magnav_gym  # noqa: F401

    t0 = time.perf_counter()
    venv = gym.make_vec("MagNav-v0", num_envs=N_VEC, vectorization_mode="vector_entry_point")
    t_make = time.perf_counter() - t0
    venv.reset(seed=0)
    t_reset = time.perf_counter() - t0 - t_make
    t0 = time.perf_counter()
    venv.reset(seed=0)
    t_reset2 = time.perf_counter() - t0
    core = getattr(getattr(venv, "unwrapped", venv), "core", None)
    episode = int(core.max_frames) if core is not None else int(gym.spec("MagNav-v0").max_episode_steps)
    k = 32 if quick else 128
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, size=(k, N_VEC, 2)).astype(np.float32)
    state = {"i": 0, "done": 0}

    def run(n: int) -> float:
        step, acts = venv.step, actions
        i0 = state["i"]
        done = 0
        t0 = time.perf_counter()
        for i in range(i0, i0 + n):
            _, _, terminated, truncated, _ = step(acts[i % k])
            done += int(np.count_nonzero(terminated)) + int(np.count_nonzero(truncated))
        elapsed = time.perf_counter() - t0
        state["i"] = (i0 + n) % k
        state["done"] += done
        return elapsed

    b = Bench("vec", f"MagNav-v0 vector env, {N_VEC} envs (make_vec vector_entry_point)", "env-steps/s", run,
              units_per_call=N_VEC)
    # every episode has the same horizon, so all envs truncate (and autoreset) on the same step: a repeat of
    # at least episode + 1 steps holds one such burst, as training does (quick mode may miss it)
    b.min_calls = 1 if quick else episode + 1  # type: ignore[attr-defined]
    state.update(make_s=t_make, reset_s=t_reset, reset2_s=t_reset2, episode=episode)
    b.env_state = state  # type: ignore[attr-defined]
    return b, venv


def kernel_bench(n: int) -> tuple[Bench, dict]:
    from magnav_gym import params as mp
    from magnav_gym.physics import plant

    p = mp.profile("P")
    state = plant.initial_state(p, n)
    packed = np.ascontiguousarray(np.repeat(plant.pack_params(p)[None], n, axis=0))
    reference = plant.reference_array(n, 0.018, 1.5708)
    table = plant.force_table(p)
    substeps, substep, period = p.substeps, p.substep, p.control_period
    diag = np.zeros((n, len(plant.DIAG_FIELDS)))
    # a slow sine of the magnet x setpoint (the reference's own 18 mm, 1.5708 rad/s sine), so the MO moves;
    # one period = 4 s = a whole number of frames at 30 Hz, so cycling the pre-built commands is seamless
    frames = max(1, int(round(2 * np.pi / 1.5708 / period)))
    ts = np.arange(frames) * period
    commands = [np.ascontiguousarray(np.column_stack([np.full(n, 0.018 * np.sin(1.5708 * t)), np.zeros(n)]))
                for t in ts]
    info = {"p": p, "state": state, "frames": frames, "x_min": np.inf, "x_max": -np.inf, "i": 0,
            "substeps": substeps, "period": period}
    advance = plant.advance

    def run(calls: int) -> float:
        i0 = info["i"]
        t0 = time.perf_counter()
        for i in range(i0, i0 + calls):
            advance(state, commands[i % frames], packed, reference, table, substeps, substep, diag)
        elapsed = time.perf_counter() - t0
        info["i"] = (i0 + calls) % frames
        x = state[:, plant.S_X]
        info["x_min"] = min(info["x_min"], float(x.min()))
        info["x_max"] = max(info["x_max"], float(x.max()))
        return elapsed

    def us_per_sim_second(elapsed: float, calls: int) -> float:
        return elapsed / (calls * period * n) * 1e6

    def ns_per_substep(elapsed: float, calls: int) -> float:
        return elapsed / (calls * substeps * n) * 1e9

    b = Bench(f"kernel{n}", f"plant.advance kernel, N={n}", "us wall / simulated s / env", run,
              convert=us_per_sim_second, extra={"ns_per_substep": ns_per_substep})
    return b, info


# ------------------------------------------------------------------------------------------------ first call
FIRST_CALL_CODE = r"""
import json, sys, time
t0 = time.perf_counter()
import magnav_gym
t_import = time.perf_counter() - t0
numba_after_import = "numba" in sys.modules
import gymnasium as gym
t1 = time.perf_counter()
env = gym.make("MagNav-v0")
t_make = time.perf_counter() - t1
env.reset(seed=0)
t_reset = time.perf_counter() - t1
env.step(env.action_space.sample())
t_first = time.perf_counter() - t1
t2 = time.perf_counter()
env.step(env.action_space.sample())
t_second = time.perf_counter() - t2

import numba.core.registry
import magnav_gym.physics as phys
from magnav_gym import params as mp
t3 = time.perf_counter()
table = phys.force_table(mp.profile("P"))
t_table_call = time.perf_counter() - t3
hits = misses = 0
missed = []
seen = set()
for name, mod in list(sys.modules.items()):
    if not name.startswith("magnav_gym"):
        continue
    for attr, obj in list(vars(mod).items()):
        if isinstance(obj, numba.core.registry.CPUDispatcher) and id(obj) not in seen:
            seen.add(id(obj))
            st = obj.stats
            hits += sum(st.cache_hits.values())
            misses += sum(st.cache_misses.values())
            if st.cache_misses:
                missed.append(f"{name.rsplit('.', 1)[-1]}.{attr}")
print("RESULT " + json.dumps({
    "import_s": t_import, "numba_imported_by_import": numba_after_import,
    "make_s": t_make, "make_reset_s": t_reset, "make_reset_step_s": t_first, "second_step_s": t_second,
    "table_build_s": table.build_seconds, "table_call_s": t_table_call,
    "cache_hits": hits, "cache_misses": misses, "missed": sorted(missed),
    "cache_dir": __import__("numba").config.CACHE_DIR,
}))
"""


def first_call(label: str, env_extra: dict | None = None) -> dict:
    env = dict(os.environ)
    if env_extra:
        env.update(env_extra)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", FIRST_CALL_CODE], capture_output=True, text=True, env=env,
                          timeout=900)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        print(f"  [{label}] subprocess failed (rc={proc.returncode}):\n{proc.stderr[-3000:]}")
        return {"label": label, "failed": True, "stderr": proc.stderr[-3000:]}
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    r = json.loads(line[len("RESULT "):])
    r["label"], r["process_wall_s"] = label, wall
    r["warm"] = r["cache_misses"] == 0 and r["cache_hits"] > 0
    r["cache_state"] = ("warm (all loaded from cache)" if r["warm"] else
                        "cold (compiled)" if r["cache_hits"] == 0 else
                        f"partly warm ({r['cache_hits']} loaded, {r['cache_misses']} compiled)")
    print(f"  [{label}] import magnav_gym {r['import_s'] * 1e3:.1f} ms (numba imported: "
          f"{r['numba_imported_by_import']}); first make {r['make_s']:.3f} s, make+reset "
          f"{r['make_reset_s']:.3f} s, make+reset+step {r['make_reset_step_s']:.3f} s; second step "
          f"{r['second_step_s'] * 1e6:.0f} us; force table build {r['table_build_s'] * 1e3:.1f} ms; "
          "numba cache: "
          f"{r['cache_state']} (hits {r['cache_hits']}, misses {r['cache_misses']}); subprocess wall "
          f"{wall:.2f} s")
    if r["missed"]:
        print(f"           compiled (cache miss): {', '.join(r['missed'])}")
    return r


# ------------------------------------------------------------------------------------------------ machine
def machine_info() -> dict[str, str]:
    import gymnasium
    import numba

    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count() or 0
    try:
        import mujoco

        mj = mujoco.__version__
    except ImportError:
        mj = "not installed"
    import magnav_gym

    try:
        layer = numba.threading_layer()  # known once a parallel kernel has run
    except ValueError:
        layer = f"configured {numba.config.THREADING_LAYER}"
    return {
        "platform": platform.platform(),
        "cpu": cpu,
        "cores": f"{os.cpu_count()} logical ({affinity} usable), numba threads {numba.get_num_threads()} "
                 f"({layer} threading layer)",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "gymnasium": gymnasium.__version__,
        "mujoco": mj,
        "magnav_gym": magnav_gym.__version__,
    }


# ------------------------------------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help="fewer repeats and shorter loops (smoke test, < 60 s)")
    ap.add_argument("--repeats", type=int, default=None, help="timed repeats per figure (default 3; quick 2)")
    ap.add_argument("--seconds", type=float, default=None,
                    help="target seconds per repeat (default 1.5; quick 0.2)")
    ap.add_argument("--cold-cache", action="store_true",
                    help="add a third first-call run against an empty temporary NUMBA_CACHE_DIR (true "
                         "first install: every kernel compiled; can take minutes; the package's own cache "
                         "is untouched)")
    args = ap.parse_args(argv)
    quick = args.quick
    repeats = args.repeats or (2 if quick else 3)
    seconds = args.seconds or (0.15 if quick else 1.5)
    warmup = 0.03 if quick else 0.3
    t_start = time.perf_counter()
    phases: list[tuple[str, float]] = []

    def phase(name: str, since: list[float] = [t_start]) -> None:
        now = time.perf_counter()
        phases.append((name, now - since[0]))
        since[0] = now

    import gymnasium as gym

    print(f"bench_env.py ({'quick' if quick else 'full'}): {repeats} repeats x ~{seconds} s per figure, "
          f"warm-up ~{warmup} s\n")

    # --- 6 (first): first-call cost, in fresh subprocesses, before this process warms anything -----------
    print("First-call cost (fresh subprocess each):")
    first_runs = [first_call("run 1"), first_call("run 2")]
    cold_run = None
    if args.cold_cache:
        with tempfile.TemporaryDirectory(prefix="bench_numba_cache_") as tmp:
            cold_run = first_call("empty cache (NUMBA_CACHE_DIR=tmp)", {"NUMBA_CACHE_DIR": tmp})
    print()
    phase("first-call subprocesses")

    # --- 1-5: throughput, interleaved -------------------------------------------------------------------
    t0 = time.perf_counter()
    import magnav_gym  # noqa: F401  (registers MagNav-v0)

    t_import_here = time.perf_counter() - t0
    benches: list[Bench] = []
    envs: list[object] = []
    b, e = single_env_bench("pendulum", "Gymnasium Pendulum-v1 (gym.make)", lambda: gym.make("Pendulum-v1"))
    benches.append(b)
    envs.append(e)
    mujoco_note = ""
    try:
        import mujoco  # noqa: F401

        b, e = single_env_bench("cheetah", "MuJoCo HalfCheetah-v5 (gym.make)",
                                lambda: gym.make("HalfCheetah-v5"))
        benches.append(b)
        envs.append(e)
    except Exception as exc:  # ImportError, gymnasium.error.DependencyNotInstalled, ...
        mujoco_note = f"HalfCheetah-v5 skipped: {type(exc).__name__}: {exc}"
        print(f"NOTE: {mujoco_note}\n")
    b, e = single_env_bench("magnav", "MagNav-v0 (gym.make)", lambda: gym.make("MagNav-v0"))
    benches.append(b)
    envs.append(e)
    b, venv = vector_env_bench(quick)
    benches.append(b)
    kernel_infos = {}
    for n in (1, N_VEC):
        b, info = kernel_bench(n)
        benches.append(b)
        kernel_infos[b.key] = info
    by_key = {b.key: b for b in benches}
    phase("env creation")

    print("Warm-up and calibration:")
    for b in benches:
        b.calibrate(seconds, warmup)
        print(f"  {b.what}: {b.calls} calls per repeat")
    print()
    phase("warm-up + calibration")
    load_before, jiffies_before = load_average(), cpu_jiffies()
    for r in range(repeats):
        print(f"Round {r + 1}/{repeats}:")
        for b in benches:
            v = b.repeat_once()
            ex = "".join(f", {k} {fmt_num(vals[-1])}" for k, vals in b.extra_results.items())
            print(f"  {b.what}: {fmt_num(v)} {b.unit}{ex} (cpu/wall {b.cpu_per_wall[-1]:.2f})")
    jiffies_after = cpu_jiffies()
    steal = float("nan")
    if jiffies_before and jiffies_after and jiffies_after[0] > jiffies_before[0]:
        steal = 100.0 * (jiffies_after[1] - jiffies_before[1]) / (jiffies_after[0] - jiffies_before[0])
    contention = (f"load average {load_before} before / {load_average()} after the timed rounds; "
                  f"hypervisor steal {steal:.0f} % of CPU time during them")
    phase("timed rounds")
    print(f"Machine load: {contention}")
    print("  (cpu/wall = process CPU time / wall time of the loop: ~1 for a single-threaded loop that had a "
          "core to itself; lower means it was preempted)")
    print()

    rows: list[tuple[str, str, str, str]] = []

    def add(what: str, figure: str, unit: str, note: str = "") -> None:
        rows.append((what, figure, unit, note))

    def ratio_values(a: str, b: str) -> list[float]:
        return [x / y for x, y in zip(by_key[a].results, by_key[b].results)]

    print("Throughput (median, min-max over repeats):")
    for key in ("pendulum", "cheetah", "magnav"):
        if key not in by_key:
            continue
        b = by_key[key]
        st = b.env_state  # type: ignore[attr-defined]
        print(f"  {b.what}: {spread_text(b.results)} {b.unit}")
        med, lo, hi = summary(b.results)
        add(b.what, fmt_rate(med), b.unit, f"min-max {fmt_rate(lo)}-{fmt_rate(hi)}; {st['resets']} resets in "
            f"loop; cpu/wall {statistics.median(b.cpu_per_wall):.2f}")
    if "cheetah" in by_key:
        rv = ratio_values("magnav", "cheetah")
        med, lo, hi = summary(rv)
        verdict = "ok" if med >= HALF_CHEETAH_TARGET else "below target"
        print(f"  ratio MagNav-v0 / HalfCheetah-v5: {spread_text(rv)} "
              f"(target >= {HALF_CHEETAH_TARGET:g}x: {verdict})")
        add("ratio MagNav-v0 / HalfCheetah-v5", f"{med:.2f}", "x",
            f"per-round min-max {lo:.2f}-{hi:.2f}; target >= {HALF_CHEETAH_TARGET:g}x: {verdict}")
    else:
        add("ratio MagNav-v0 / HalfCheetah-v5", "n/a", "x", mujoco_note)
    rv = ratio_values("magnav", "pendulum")
    med, lo, hi = summary(rv)
    print(f"  ratio MagNav-v0 / Pendulum-v1: {spread_text(rv)}")
    add("ratio MagNav-v0 / Pendulum-v1", f"{med:.2f}", "x", f"per-round min-max {lo:.2f}-{hi:.2f}")

    b = by_key["vec"]
    med, lo, hi = summary(b.results)
    verdict = "ok" if med >= VECTOR_TARGET else "below target"
    done = b.env_state["done"]  # type: ignore[attr-defined]
    print(f"  {b.what}: {spread_text(b.results)} {b.unit} (target >= {VECTOR_TARGET:,.0f}: {verdict})")
    add(b.what, fmt_rate(med), b.unit, f"min-max {fmt_rate(lo)}-{fmt_rate(hi)}; target >= "
        f"{VECTOR_TARGET:,.0f}: {verdict}; {done} episode ends (internal autoreset); cpu/wall "
        f"{statistics.median(b.cpu_per_wall):.2f}")
    vec_per_single = [x / y for x, y in zip(b.results, by_key["magnav"].results)]
    print(f"  vector env / single env: {spread_text(vec_per_single)} x")
    st = b.env_state  # type: ignore[attr-defined]
    burst = "include" if b.calls > st["episode"] else "do NOT include"
    print(f"  vector env: {b.calls} steps per repeat (repeats {burst} the synchronous truncation + "
          f"autoreset of all {N_VEC} envs every {st['episode'] + 1} steps); make_vec {st['make_s']:.2f} s, "
          f"first reset {st['reset_s']:.2f} s, second reset {st['reset2_s']:.2f} s")
    add(f"MagNav-v0 vector env, reset() of all {N_VEC} envs", f"{st['reset2_s'] * 1e3:.0f}", "ms",
        f"second reset (first {st['reset_s'] * 1e3:.0f} ms); make_vec {st['make_s'] * 1e3:.0f} ms; "
        f"timed repeats {burst} one autoreset burst")

    for key in ("kernel1", "kernel1024"):
        b = by_key[key]
        info = kernel_infos[key]
        med, lo, hi = summary(b.results)
        ns = b.extra_results["ns_per_substep"]
        nmed, nlo, nhi = summary(ns)
        rt = 1e6 / med  # simulated seconds per wall second per env
        travel = 1e3 * (info["x_max"] - info["x_min"])
        print(f"  {b.what}: {spread_text(b.results)} {b.unit}; {spread_text(ns)} ns/substep "
              f"({info['substeps']} substeps of {info['period'] / info['substeps'] * 1e6:.0f} us per call); "
              f"MO x travelled over {travel:.1f} mm")
        add(b.what, fmt_num(med), b.unit,
            f"min-max {fmt_num(lo)}-{fmt_num(hi)}; = {rt:,.0f}x real time per env; cpu/wall "
            f"{statistics.median(b.cpu_per_wall):.2f}")
        add(f"plant.advance kernel, N={info['state'].shape[0]}, per substep", fmt_num(nmed),
            "ns / substep / env",
            f"min-max {fmt_num(nlo)}-{fmt_num(nhi)}; {info['substeps']} substeps per "
            f"{info['period'] * 1e3:.1f} ms call; MO x range {travel:.1f} mm")
    print()

    # first-call rows
    for r in first_runs + ([cold_run] if cold_run else []):
        if r.get("failed"):
            add(f"first call [{r['label']}]", "failed", "", "see output above")
            continue
        add(f"first call [{r['label']}]: import magnav_gym", f"{r['import_s'] * 1e3:.0f}", "ms",
            f"fresh process; includes importing gymnasium; numba imported: {r['numba_imported_by_import']}")
        add(f"first call [{r['label']}]: gym.make + reset + step", f"{r['make_reset_step_s']:.2f}", "s",
            f"make {r['make_s']:.2f} s; numba cache {r['cache_state']}; force table "
            f"{r['table_build_s'] * 1e3:.0f} ms")
    r0 = next((r for r in first_runs if not r.get("failed")), None)
    if r0:
        add("force_table(p).build_seconds", f"{r0['table_build_s'] * 1e3:.0f}", "ms",
            "Profile P grid, built once per geometry (lru-cached)")

    # --- 7: memory --------------------------------------------------------------------------------------
    del venv
    acts = np.random.default_rng(1).uniform(-1.0, 1.0, size=(50, N_VEC, 2)).astype(np.float32)  # untraced
    tracemalloc.start()
    tm_venv = gym.make_vec("MagNav-v0", num_envs=N_VEC, vectorization_mode="vector_entry_point")
    tm_venv.reset(seed=1)
    for k in range(50):
        tm_venv.step(acts[k])
    tm_current, tm_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    del tm_venv
    phase("memory")
    envs_run = ", ".join(name for key, name in (("pendulum", "Pendulum"), ("cheetah", "HalfCheetah"),
                                                 ("magnav", "MagNav")) if key in by_key)
    maxrss_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    child_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    print(f"Memory: peak RSS of this process {maxrss_kib / 1024:.0f} MiB (ru_maxrss {maxrss_kib} KiB, after "
          f"everything above); largest first-call subprocess {child_kib / 1024:.0f} MiB")
    print(f"  tracemalloc, vector env ({N_VEC} envs) creation + reset + 50 steps: peak "
          f"{tm_peak / 2**20:.1f} MiB, "
          f"still held at the end {tm_current / 2**20:.1f} MiB (Python allocations only: Python objects and "
          "NumPy buffers; not numba/LLVM or other C-level allocations)")
    add("peak RSS, this process (ru_maxrss)", f"{maxrss_kib / 1024:.0f}", "MiB",
        f"after all of the above ({envs_run} envs, {N_VEC}-env vector env, kernels)")
    add("peak RSS, fresh first-call subprocess", f"{child_kib / 1024:.0f}", "MiB",
        "import + gym.make + reset + step (RUSAGE_CHILDREN)")
    add(f"tracemalloc peak, vector env ({N_VEC}) creation + 50 steps", f"{tm_peak / 2**20:.1f}", "MiB",
        "Python allocations only (objects + NumPy buffers), not numba/C")

    # --- table --------------------------------------------------------------------------------------
    mi = machine_info()
    total = time.perf_counter() - t_start
    print()
    print(f"## MagNav-v0 speed ({'quick' if quick else 'full'} run, {repeats} repeats, median)\n")
    print("| what | figure | unit | note |")
    print("|---|---:|---|---|")
    for what, fig, unit, note in rows:
        print(f"| {what} | {fig} | {unit} | {note.replace('|', '/')} |")
    print()
    print("Machine: " + "; ".join(f"{k} {v}" for k, v in mi.items()))
    print(f"Load: {contention}")
    print(f"(import magnav_gym in this process after gymnasium: {t_import_here * 1e3:.1f} ms; "
          "script wall time "
          f"{total:.0f} s: " + ", ".join(f"{k} {v:.0f} s" for k, v in phases) + ")")
    for e in envs:
        e.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
