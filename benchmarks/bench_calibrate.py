"""Wall time of one calibration of each kind on this machine (a benchmark, not a test).

    python benchmarks/bench_calibrate.py            # the shipped example log, then the paper's targets
    python benchmarks/bench_calibrate.py --log-only
    python benchmarks/bench_calibrate.py --recovery 12 [--backend ray]   # the recovery study instead
    python benchmarks/bench_calibrate.py --draws 20 [--json out.json]   # issue 25's identifiability test
    python benchmarks/bench_calibrate.py --gain-profiles results/pc   # per-gain profiles of a target fit

Prints, per kind: wall time, the work done (plants replayed / closed-loop episodes) and its rate, and
what the fit found (so the timing belongs to a fit that worked). ``--recovery N`` fits the example run
regenerated with N noise realisations (``calibrate.recovery_study``) and prints, per parameter, the
scatter of the errors against the single fits' reported (profile) standard deviations. ``--draws N``
fits N hidden parameter sets drawn within the example's bounds (``calibrate.recovery_cases``: the three
scripted controllers and four scenarios in turn, starts 30 % away, the first ``--frames`` frames of each
log, a small search) and checks issue 25's property: every parameter reported identified within 3 of its
reported standard deviations of the truth in >= 95 % of the fits, none reported identified at < 1 % with
an error > 10 %. ``--gain-profiles DIR`` profiles every controller gain of a finished target-metric fit
(``magnav calibrate calibration/paper_controllers.yaml --out DIR``): see ``gain_profiles``.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log-only", action="store_true", help="only the log fit (the target fit takes minutes)")
    ap.add_argument("--recovery", type=int, default=0, metavar="N", help="instead: the recovery study over N logs")
    ap.add_argument("--draws", type=int, default=0, metavar="N", help="instead: N drawn hidden sets (issue 25)")
    ap.add_argument("--frames", type=int, default=150, help="--draws: frames of each log fitted (default 150, "
                    "the slow test's)")
    ap.add_argument("--json", default=None, help="--draws: also write the per-fit rows here")
    ap.add_argument("--draw-seed", type=int, default=0, help="--draws: the seed of recovery_cases (default 0, "
                    "the slow test's first 4)")
    ap.add_argument("--backend", default="local", choices=["local", "ray"])
    ap.add_argument("--gain-profiles", default=None, metavar="DIR", help="instead: profile the gains of this fit")
    args = ap.parse_args()
    if args.gain_profiles:
        return gain_profiles(args.gain_profiles)
    if args.draws:
        return draws(args.draws, args.frames, args.backend, args.json, args.draw_seed)
    if args.recovery:
        return recovery(args.recovery, args.backend)
    from magnav_gym.experiments.calibrate import calibrate, find_spec

    rows = []
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        out = calibrate(find_spec("calibration/example.yaml"), out=os.path.join(d, "log"), quiet=True,
                        progress=False)
        wall = time.perf_counter() - t
        rep = json.loads((out / "calibration.json").read_text())
        n = rep["optimiser"]["replayed_plants"]
        rows.append(("log fit (example_log.csv, 610 frames, 4 free + latency 0-5)", wall,
                     f"{n} plants replayed, {n * rep['frames'] / wall:,.0f} plant-frames/s; latency "
                     f"{rep['latency']['value']}, k_r0 {rep['parameters']['contact.rolling_k0']['value']:.4g}"))
        if not args.log_only:
            t = time.perf_counter()
            out = calibrate(find_spec("calibration/paper_fit.yaml"), out=os.path.join(d, "paper"), quiet=True,
                            progress=False)
            wall = time.perf_counter() - t
            rep = json.loads((out / "calibration.json").read_text())
            rows.append(("target fit (paper_fit.yaml: Tables 4-5, 3 modes, latency 0-9 + 2 continuous)", wall,
                         f"{rep['episodes']} closed-loop episodes, {rep['episodes'] / wall:,.0f} episodes/s; "
                         f"{rep['within_tolerance']} of {rep['n_cells']} targets within ±15 %"))
    print("| calibration | wall time (s) | note |\n|---|---:|---|")
    for name, wall, note in rows:
        print(f"| {name} | {wall:.1f} | {note} |")


def draws(n: int, frames: int, backend: str, json_path: str | None, seed: int = 0) -> None:
    from magnav_gym.experiments.calibrate import RECOVERY_SEARCH as DRAW_SEARCH
    from magnav_gym.experiments.calibrate import recovery_cases, recovery_fits, recovery_verdicts
    from magnav_gym.experiments.execution import make_backend

    cases = recovery_cases(n, seed, frames=frames, search=DRAW_SEARCH)
    be = make_backend(backend)
    t = time.perf_counter()
    try:
        rows = recovery_fits(cases, backend=be)
    finally:
        be.shutdown()
    wall = time.perf_counter() - t
    print(f"{n} hidden sets (recovery_cases(seed {seed}), first {frames} frames, search {DRAW_SEARCH}), {wall:.0f} s on "
          f"the {backend} backend, load average {os.getloadavg()[0]:.1f}\n")
    print("| seed | controller | scenario | latency (fit/true, verdict) | " + " | ".join(
        k.split(".")[-1] + " err / std / local / verdict" for k in rows[0]["params"]) + " | s |")
    print("|---|---|---|---|" + "---|" * len(rows[0]["params"]) + "---:|")
    for r in rows:
        cells = [f"{100 * p['error']:+.2f} % / " + (f"{100 * p['rel_std']:.2f} %" if p["rel_std"] != float("inf")
                                                   else "-") + " / " +
                 (f"{100 * p['local_rel_std']:.2f} %" if p["local_rel_std"] is not None else "-") +
                 f" / {p['identified']}" for p in r["params"].values()]
        print(f"| {r['seed']} | {r['policy']} | {r['scenario']} | {r['latency']}/{r['latency_true']} "
              f"{r['latency_identified']} | " + " | ".join(cells) + f" | {r['wall_seconds']:.0f} |")
    v = recovery_verdicts(rows)
    print(f"\nidentified (fit, parameter) pairs: {v['identified']}; within 3 reported std of the truth: "
          f"{v['within_3_std']} ({100 * v['within_3_std'] / max(v['identified'], 1):.0f} %); fits with every "
          f"identified parameter within: {v['fits_all_within']} of {v['fits']}; identified at < 1 % with an error "
          f"> 10 %: {v['false_precision'] or 'none'}")
    lat_ok = sum(r["latency"] == r["latency_true"] for r in rows if r["latency_identified"] == "yes")
    print(f"latency identified in {sum(r['latency_identified'] == 'yes' for r in rows)} of {n} fits, exact in "
          f"{lat_ok} of those")
    if json_path:
        from pathlib import Path

        Path(json_path).write_text(json.dumps(rows, indent=1, default=float))


def gain_profiles(fit_dir: str, other_grid: int = 9) -> None:
    """The profile verdict on a target-metric fit's controller gains (issue 22: "the identifiability verdict of
    each gain"). A gain of controller m acts only on m's metrics, so its profile needs only m's other free gains
    re-optimised: at every ``profile_points`` value of the gain (in the search's units, log10 for log_scale), the
    other gain of the same controller takes the best of ``other_grid`` values across its bounds and its fitted
    value (one closed-loop batch per gain, on the fit's trial seed). chi2 is the fit's: relative errors over the
    tolerance, squared, m's cells (the others' are constant along the profile). The threshold 3.84 is then in
    tolerance units, not a noise level: a gain whose profile stays below it everywhere cannot be pinned by the
    targets at that tolerance; a statistical interval would need each metric's Monte Carlo standard error in
    place of the tolerance."""
    from pathlib import Path

    import numpy as np

    from magnav_gym.experiments import calibrate as C
    from magnav_gym.experiments.rollout import trial_seeds

    rep = json.loads((Path(fit_dir) / "calibration.json").read_text())
    spec = C.load_spec(rep["spec"])
    settings, tol, tseed, _ = C._load_targets(spec)
    seeds = {st.name: trial_seeds(tseed, st.trials) for st in settings}
    fitted = rep["fitted"]
    free = [f for f in spec.free if C.controller_param(f.param) is not None]
    u = {f.param: (np.log10(fitted[f.param]) if f.log_scale else fitted[f.param]) for f in free}
    bounds = {f.param: ((np.log10(f.lower), np.log10(f.upper)) if f.log_scale else (f.lower, f.upper)) for f in free}
    t0 = time.perf_counter()
    print(f"| gain | fitted | profile 95 % interval (tolerance units) | max rise | verdict | points x others |\n"
          "|---|---:|---|---:|---|---|")
    for f in free:
        mode = C.controller_param(f.param)[0]
        others = [g for g in free if g is not f and C.controller_param(g.param)[0] == mode]
        lo, hi = bounds[f.param]
        pts = C.profile_points(u[f.param], lo, hi, 0.02 * (hi - lo))
        grids = [np.append(np.linspace(*bounds[g.param], other_grid), u[g.param]) for g in others]
        combos = np.array(np.meshgrid(*grids, indexing="ij")).reshape(len(others), -1).T if others else np.zeros((1, 0))
        cands = []
        for v in pts:
            for row in combos:
                c = {g.param: float(fitted[g.param]) for g in free}
                for g, w in [(f, v)] + list(zip(others, row)):
                    c[g.param] = float(10.0 ** w if g.log_scale else w)
                cands.append(c)
        cands.append({g.param: float(fitted[g.param]) for g in free})  # the fit itself
        chi = np.zeros(len(cands))
        for st in settings:
            if mode not in st.targets:
                continue
            m = C.closed_loop_metrics(st, mode, cands, seeds[st.name])
            for k, target in st.targets[mode].items():
                chi += np.nan_to_num((m[k] / target - 1.0) / tol, nan=1e3) ** 2
            chi += np.where(m["lost"], C.LOST_PENALTY, 0.0)
        prof = chi[:-1].reshape(len(pts), len(combos)).min(axis=1)
        vals, prof = np.append(pts, u[f.param]), np.append(prof, chi[-1])
        order = np.argsort(vals)
        summ = C.profile_summary(vals[order], prof[order], u[f.param])
        verdict = C.profile_verdict(summ, u[f.param]) if not f.log_scale else (
            "no" if not (summ["rises_lower"] and summ["rises_upper"]) else
            C._verdict(np.log(10) * summ["std"]))  # a log10 std -> a relative std
        iv = [10.0 ** x if f.log_scale else x for x in summ["interval"]]
        print(f"| {f.param} | {fitted[f.param]:.4g} | [{iv[0]:.3g}, {iv[1]:.3g}]"
              + ("" if summ["rises_lower"] and summ["rises_upper"] else " (reaches a bound)")
              + f" | {summ['max_rise']:.3g} | {verdict} | {len(pts)} x {len(combos)} |", flush=True)
    print(f"\n{time.perf_counter() - t0:.0f} s; load average {os.getloadavg()[0]:.1f}")


def recovery(n: int, backend: str) -> None:
    import numpy as np

    from magnav_gym.experiments.calibrate import EXAMPLE_HIDDEN, recovery_study
    from magnav_gym.experiments.execution import make_backend

    be = make_backend(backend)
    t = time.perf_counter()
    try:
        rows = recovery_study(n, backend=be)
    finally:
        be.shutdown()
    wall = time.perf_counter() - t
    print(f"{n} fits of the example run (episode seeds 0-{n - 1}), {wall:.0f} s on the {backend} backend; latency "
          f"exact in {sum(r['latency'] == EXAMPLE_HIDDEN['sensor.latency_frames'] for r in rows)} of {n}\n")
    print("| parameter | not identifiable | mean error | RMS error | max abs error | within 5 % | median reported "
          "(profile) rel. std | median local (Jacobian) rel. std | RMS error / reported std |\n"
          "|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for k in EXAMPLE_HIDDEN:
        if k not in rows[0]:
            continue
        no = sum(r[k]["identified"] == "no" for r in rows)
        ok = [r for r in rows if r[k]["identified"] != "no"]
        if not ok:
            print(f"| {k} | {no} of {n} fits | | | | | | | |")
            continue
        e = np.array([r[k]["error"] for r in ok])
        sd = np.array([r[k]["rel_std"] for r in ok])
        loc = np.array([r[k]["local_rel_std"] for r in ok], dtype=float)
        rms = float(np.sqrt(np.mean(e ** 2)))
        print(f"| {k} | {no} of {n} fits | {100 * e.mean():+.2f} % | {100 * rms:.2f} % | {100 * np.abs(e).max():.2f} % | "
              f"{np.mean(np.abs(e) < 0.05) * 100:.0f} % | {100 * np.median(sd):.2f} % | {100 * np.nanmedian(loc):.2f} % | "
              f"{rms / np.median(sd):.2f} |")
    print("\nper fit (error %):")
    for r in rows:
        print(f"  seed {r['seed']:2d}: " + ", ".join(f"{k.split('.')[-1]} {100 * r[k]['error']:+.2f}"
                                                   for k in EXAMPLE_HIDDEN if k in r and r[k]["identified"] != "no"))


if __name__ == "__main__":
    main()
