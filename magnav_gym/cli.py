"""``magnav`` command line. ``magnav run``: one episode of MagNav-v0 with a printed metrics line and a PNG."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np


def run_episode(scenario: str = "mc", seed: int = 0, seconds: float | None = None, out: str | None = None,
                config: str | None = None, quiet: bool = False) -> dict:
    """Run one episode of the paper's mode 1 (position only); write metrics.json, run.yaml, run.png."""
    import gymnasium as gym

    import magnav_gym  # noqa: F401
    from magnav_gym.config import write_run_record
    from magnav_gym.controllers import Mode1
    from magnav_gym.fileio import atomic_write_text
    from magnav_gym.physics import plant as P

    overrides = {"scenario.horizon": seconds} if seconds else None
    env = gym.make("MagNav-v0", config=config, scenario=None if config else scenario, overrides=overrides,
                   max_episode_steps=-1)
    core = env.unwrapped.core
    policy = Mode1(env.unwrapped.config)
    obs, info0 = env.reset(seed=seed, options=policy.reset_options())
    state = None
    rows = {k: [] for k in ("t", "x_ref", "x", "x_m", "theta_m", "N", "x_cam")}
    t0 = time.perf_counter()
    while True:
        action, state = policy.predict(obs, state)
        obs, r, term, trunc, info = env.step(action)
        s = info["state"]
        for k, v in (("t", s[P.S_T]), ("x_ref", info["x_ref"]), ("x", s[P.S_X]), ("x_m", s[P.S_X_M]),
                     ("theta_m", s[P.S_THETA_M]), ("N", info["normal_force_max"]),
                     ("x_cam", env.unwrapped.layout.get(obs, "x_cam"))):
            rows[k].append(float(v))
        if term or trunc:
            break
    wall = time.perf_counter() - t0
    m = info["metrics"]
    line = (f"MagNav-v0 [{scenario}, seed {seed}, mode 1 (position only), {m['T']:.1f} s]: "
            f"Er {m['Er'] * 1e3:.3f} mm | ErMax {m['ErMax'] * 1e3:.3f} mm | In {m['In']:.3e} N^2 s | "
            f"NMax {m['NMax'] * 1e6:.3f} uN | N_rms {m['N_rms'] * 1e6:.3f} uN | "
            f"{'terminated' if term else 'truncated'} | {len(rows['t'])} steps in {wall:.2f} s")
    result = {"metrics": m, "terminated": bool(term), "steps": len(rows["t"]), "wall_seconds": wall,
              "perturbation": env.unwrapped.perturbation}
    if out:
        outdir = Path(out)
        outdir.mkdir(parents=True, exist_ok=True)
        write_run_record(outdir, env.unwrapped.config, {"seed": seed})
        atomic_write_text(outdir / "metrics.json", json.dumps(result, indent=2))
        result["figure"] = str(_plot(rows, outdir / "run.png", core.n_limit))
    if not quiet:
        print(line)
        if out:
            print(f"wrote {out}/metrics.json, {out}/run.yaml, {result['figure']}")
    return result


def _plot(rows: dict, path: Path, n_limit: float) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array(rows["t"])
    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    ax[0].plot(t, np.array(rows["x_ref"]) * 1e3, "k--", label="x* (reference)")
    ax[0].plot(t, np.array(rows["x"]) * 1e3, label="x (MO, true)")
    ax[0].plot(t, np.array(rows["x_m"]) * 1e3, alpha=0.7, label="x_m (magnet)")
    ax[0].set_ylabel("position (mm)")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[1].plot(t, np.degrees(rows["theta_m"]))
    ax[1].set_ylabel("magnet tilt (deg)")
    ax[2].plot(t, np.array(rows["N"]) * 1e6, label="N (peak per step)")
    ax[2].axhline(n_limit * 1e6, color="r", ls=":", label="N_max")
    ax[2].set_ylabel("normal force (uN)")
    ax[2].set_xlabel("t (s)")
    ax[2].legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    from magnav_gym.fileio import save_figure

    return save_figure(fig, path)


class _Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default unless its help already says it (or there is none to show)."""

    def _get_help_string(self, action):
        h = action.help or ""
        if "default" in h or action.default in (None, False, argparse.SUPPRESS) or action.required:
            return h
        return super()._get_help_string(action)


def main(argv: list[str] | None = None) -> int:
    from magnav_gym import __version__

    fmt = _Formatter
    ap = argparse.ArgumentParser(prog="magnav", description=__doc__, formatter_class=fmt)
    ap.add_argument("--version", action="version", version=f"magnav-gym {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    _add_parser = sub.add_parser

    def add_parser(name, **kw):  # every subcommand shows its defaults in --help
        return _add_parser(name, formatter_class=fmt, **kw)

    sub.add_parser = add_parser
    r = sub.add_parser("run", help="one episode of MagNav-v0 under the paper's mode 1; metrics + PNG")
    r.add_argument("--scenario", default="mc", help="scenario preset (scenarios.SCENARIOS: mc, sim, bench, random, "
                   "sine, multisine, point_to_point, chirp, transit, triangle, train_mix)")
    r.add_argument("--config", default=None, help="a YAML env config (instead of --scenario)")
    r.add_argument("--seed", type=int, default=0, help="episode seed (plant, reference and noise)")
    r.add_argument("--seconds", type=float, default=None, help="horizon in s (default: the scenario's)")
    r.add_argument("--out", default=None, help="output folder (default: a new runs/run-<time>)")
    r.add_argument("--overwrite", action="store_true", help="write into a non-empty --out (replacing its files)")
    e = sub.add_parser("evaluate", help="evaluate a policy (scripted name or SB3 .zip) on sampled plants")
    e.add_argument("--policy", required=True, help="mode1 | mode2 | mode3 (the project's baselines) | mode1-paper | "
                   "mode2-paper | mode3-paper (the paper's controllers, docs/model.md §5.8) | a shipped policy (ppo, "
                   "sac, ppo-lagrangian) | a run folder or model.zip")
    e.add_argument("--scenario", default="mc", help="scenario preset on top of the policy's env")
    e.add_argument("--config", default=None, help="a YAML env config (instead of the policy's env + --scenario)")
    e.add_argument("--episodes", type=int, default=100, help="episodes (trials), 1..100000")
    e.add_argument("--seed", type=int, default=7, help="Monte Carlo seed of the trial seeds")
    e.add_argument("--out", default=None, help="output folder (default: a new results/eval-<policy>-<scenario>-<time>)")
    e.add_argument("--overwrite", action="store_true", help="write into a non-empty --out (replacing its files)")
    e.add_argument("--allow-pickle", action="store_true",
                   help="load SB3 zips and vecnormalize.pkl files with pickle: a crafted file can run any code; "
                        "only for files you trust (default: weights and JSON statistics only)")
    rp = sub.add_parser("reproduce", help="regenerate the paper's Tables 2, 4, 5, 6 and Figures 6-10")
    rp.add_argument("--quick", action="store_true", help="reduced run (24 trials, coarse Pareto grid)")
    rp.add_argument("--resume", action="store_true", help="continue an interrupted run (--out or the latest)")
    rp.add_argument("--out", default=None, help="results folder (default results/reproduce-<time>)")
    rp.add_argument("--trials", type=int, default=None, help="Monte Carlo trials per mode (default 500)")
    rp.add_argument("--seed", type=int, default=None,
                    help="Monte Carlo seed of Tables 5, 2 and 6 (default 7, the paper's); another seed measures the "
                         "controllers on trials their gains were never tuned on")
    rp.add_argument("--controllers", choices=("ours", "paper", "both"), default=None,
                    help="controller set: ours (mode1/2/3, the project's improved baselines; the default of a new "
                         "run), paper (mode1-paper/2-paper/3-paper, as the paper describes them) or both side by "
                         "side, with issue 22's goal per set (docs/model.md §5.8); --resume keeps the run's own")
    rp.add_argument("--no-learned", action="store_true",
                    help="skip the stage of the shipped learned controllers (a full magnav benchmark of them)")
    t = sub.add_parser("train", help="train SB3 PPO, SAC or TQC on MagNav-v0 (configs/agents/<algo>.yaml)")
    t.add_argument("--algo", required=True, choices=["ppo", "sac", "tqc"],
                   help="Stable-Baselines3 algorithm (tqc: sb3-contrib's)")
    t.add_argument("--timesteps", type=int, default=None, help="total env steps (default: the config's)")
    t.add_argument("--seed", type=int, default=0, help="training seed (torch, env streams)")
    t.add_argument("--seeds", default=None, help="several seeds, e.g. 0-4 or 0,2,5: one run each in --out/seed<k>")
    t.add_argument("--out", default=None, help="run folder (default runs/train/<algo>-seed<seed>)")
    t.add_argument("--config", default=None, help="rl_zoo3-format hyperparameter YAML")
    t.add_argument("--env-config", default=None, help="env YAML (as for gym.make(config=...))")
    t.add_argument("--n-envs", type=int, default=None, help="batched envs (default: the config's n_envs)")
    t.add_argument("--checkpoint-every", type=int, default=50_000, help="env steps between checkpoints")
    t.add_argument("--eval-every", type=int, default=50_000, help="env steps between evaluation episodes")
    t.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out")
    t.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest for these MLPs)")
    c = sub.add_parser("compare", help="named controllers on the Table 4, Monte Carlo and robustness tasks "
                       "(magnav benchmark restricted to them)")
    c.add_argument("--policies", default="mode1,mode2,mode3,mode1-paper,mode2-paper,mode3-paper,ppo,sac",
                   help="comma-separated names or .zip paths")
    c.add_argument("--trials", type=int, default=500, help="trials per setting")
    c.add_argument("--seed", type=int, default=7, help="Monte Carlo seed of the trial seeds")
    c.add_argument("--out", default=None, help="output folder (default results/benchmark-<time>)")
    c.add_argument("--overwrite", action="store_true", help="write into a non-empty --out (replacing its files)")
    b = sub.add_parser("benchmark", help="every controller on the evaluation suite (configs/benchmark.yaml)")
    b.add_argument("--quick", action="store_true", help="50 trials per task and a coarse mode-3 sweep")
    b.add_argument("--trials", type=int, default=None, help="trials per task (default: the suite's, 500)")
    b.add_argument("--tasks", default=None, help="comma-separated task names (default: all)")
    b.add_argument("--learned", action="append", default=None, metavar="NAME=PATH",
                   help="a learned recipe: a shipped recipe folder, a run folder or a glob of run folders "
                        "(one per training seed), e.g. ppo=runs/train/ppo-seeds/seed*; repeatable "
                        "(default: the shipped recipes)")
    b.add_argument("--no-sweep", action="store_true", help="skip the mode-3 tuning sweep of the Er-NMax figure")
    b.add_argument("--suite", default=None, help="suite file (default: the shipped configs/benchmark.yaml)")
    b.add_argument("--seed", type=int, default=None,
                   help="root of the trial seeds (default: the suite's, 7). Tune a recipe on another seed and "
                        "report on the suite's, so the reported trials never steer a choice")
    b.add_argument("--out", default=None, help="output folder (default: a new results/benchmark-<time>)")
    b.add_argument("--overwrite", action="store_true", help="write into a non-empty --out (replacing its files)")
    cs = sub.add_parser("constrained", help="the constrained task MagNav-LowLoad-v0: controllers against mode 3 "
                        "at the episode cost budget")
    cs.add_argument("--trials", type=int, default=500, help="trials")
    cs.add_argument("--seed", type=int, default=7, help="Monte Carlo seed of the trial seeds")
    cs.add_argument("--quick", action="store_true", help="a coarse mode-3 tuning sweep (for a first look)")
    cs.add_argument("--learned", action="append", default=None, metavar="NAME=PATH",
                    help="a learned recipe, as for benchmark (default: the shipped recipes)")
    cs.add_argument("--out", default=None, help="output folder (default: a new results/constrained-<time>)")
    cs.add_argument("--overwrite", action="store_true", help="write into a non-empty --out (replacing its files)")
    cal = sub.add_parser("calibrate", help="fit the plant's uncertain parameters to a recorded run (log format: "
                         "magnav_gym.experiments.calibrate)")
    cal.add_argument("spec", nargs="?", default=None,
                     help="calibration spec YAML (free parameters, bounds, log); e.g. configs/calibration/example.yaml")
    cal.add_argument("--out", default=None, help="output folder (default: a new results/calibrate-<time>)")
    cal.add_argument("--bootstrap", type=int, default=None, metavar="B",
                     help="parametric-bootstrap replicates, each a full refit (default: the spec's 'bootstrap', 0)")
    cal.add_argument("--example", default=None, metavar="CSV",
                     help="instead: write a synthetic example log (and its hidden parameters beside it) to CSV")
    cal.add_argument("--overwrite", action="store_true",
                     help="write into a non-empty --out, or replace an existing --example file")
    tn = sub.add_parser("tune", help="hyperparameter search with Ray Tune (Optuna search, ASHA early stopping)")
    tn.add_argument("--algo", required=True, choices=["ppo", "sac"], help="Stable-Baselines3 algorithm")
    tn.add_argument("--space", default=None, help="search-space file (default configs/tune/<algo>.yaml)")
    tn.add_argument("--trials", type=int, default=8, help="number of trials")
    tn.add_argument("--timesteps", type=int, default=200_000, help="env steps per trial at most")
    tn.add_argument("--eval-every", type=int, default=50_000, help="env steps between the reported evaluations")
    tn.add_argument("--out", default=None, help="output folder (default: a new results/tune-<algo>-<time>)")
    tn.add_argument("--address", default=None, help="Ray cluster address (default: a local Ray instance)")
    for sp in (rp, t, e, c, b, cs, cal):
        sp.add_argument("--backend", default="local", choices=["local", "ray"],
                        help="where the work units run: this process, or Ray (a cluster at --address, or a "
                             "local Ray instance)")
        sp.add_argument("--address", default=None, help="Ray cluster address, e.g. auto or ray://host:10001")
    b.add_argument("--resume", action="store_true", help="continue the run in --out, reusing its finished cells")
    args = ap.parse_args(argv)
    from magnav_gym.fileio import discard_unused_outputs
    from magnav_gym.params import UserInputError

    try:
        with discard_unused_outputs():  # a command that fails before writing a result leaves no folder behind
            _dispatch(args)
    except (UserInputError, FileNotFoundError, FileExistsError, PermissionError) as exc:
        # a user's mistake: one line that names it and the fix (anything else is a bug: full traceback)
        print(f"magnav: error: {_advice(args.cmd, exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print(f"magnav: {str(exc) or 'interrupted'}", file=sys.stderr)
        return 130
    return 0


def _advice(cmd: str, exc: BaseException) -> str:
    """The error line, advising only flags that ``cmd`` has (the agents' loader names --allow-pickle, which
    only ``magnav evaluate`` offers)."""
    msg = str(exc) or type(exc).__name__
    if type(exc).__name__ == "UnsafeFileError":
        if cmd == "evaluate":
            if "--allow-pickle" not in msg:
                msg += " (pass --allow-pickle only if you trust the file)"
        elif "magnav evaluate" not in msg:
            msg = msg.replace("--allow-pickle", "`magnav evaluate --allow-pickle`")
    return msg


def _dispatch(args) -> None:
    from magnav_gym.params import UserInputError

    if getattr(args, "seed", None) is not None and args.seed < 0:
        raise UserInputError(f"--seed {args.seed}: a non-negative integer")
    if args.cmd == "run":
        from magnav_gym.fileio import output_dir

        if args.seconds is not None and not (math.isfinite(args.seconds) and 0 < args.seconds <= 3600):
            raise UserInputError(f"--seconds {args.seconds}: a duration in (0, 3600] s")
        out = output_dir(args.out, "run", args.overwrite, root="runs", command="run",
                         settings={"scenario": args.scenario, "config": args.config, "seed": args.seed,
                                   "seconds": args.seconds})
        run_episode(args.scenario, args.seed, args.seconds, str(out), args.config)
    elif args.cmd == "evaluate":
        from magnav_gym.experiments.evaluate import MAX_EPISODES, evaluate, evaluate_settings
        from magnav_gym.fileio import output_dir

        if not 1 <= args.episodes <= MAX_EPISODES:
            raise UserInputError(f"--episodes {args.episodes}: an integer in 1..{MAX_EPISODES}")
        out = output_dir(args.out, f"eval-{Path(args.policy).stem}-{args.scenario}", args.overwrite,
                         command="evaluate", settings=evaluate_settings(args.policy, args.scenario, args.episodes,
                                                                        args.seed, args.config))
        from magnav_gym.experiments.execution import make_backend

        be = make_backend(args.backend, args.address)
        try:
            evaluate(args.policy, args.scenario, args.episodes, args.seed, str(out), args.config,
                     allow_pickle=args.allow_pickle, overwrite=True, backend=be)
        finally:
            be.shutdown()
    elif args.cmd == "reproduce":
        from magnav_gym.experiments.reproduce import reproduce

        if args.trials is not None and not 2 <= args.trials <= 100_000:
            raise UserInputError(f"--trials {args.trials}: need 2..100000 (at least 2 for the statistics)")
        reproduce(args.out, quick=args.quick, resume=args.resume, trials=args.trials, backend=args.backend,
                  address=args.address, controllers=args.controllers, learned=not args.no_learned,
                  seed=args.seed)
    elif args.cmd == "train":
        from magnav_agents.train import train

        if args.timesteps is not None and args.timesteps < 1:
            raise UserInputError(f"--timesteps {args.timesteps}: must be >= 1")
        kw = dict(timesteps=args.timesteps, config=args.config, env_config=args.env_config,
                  n_envs=args.n_envs, checkpoint_every=args.checkpoint_every, eval_every=args.eval_every,
                  threads=args.threads)
        if args.seeds is not None:
            from magnav_agents.train import parse_seeds, train_seeds

            if args.resume:
                raise UserInputError("--seeds continues an interrupted multi-seed run by itself; drop --resume")
            from magnav_gym.experiments.execution import make_backend

            be = make_backend(args.backend, args.address)
            try:
                train_seeds(args.algo, parse_seeds(args.seeds), out=args.out, backend=be, **kw)
            finally:
                be.shutdown()
        else:
            if args.backend != "local":
                raise UserInputError("--backend ray trains several seeds at once: use it with --seeds")
            train(args.algo, seed=args.seed, out=args.out, resume=args.resume, **kw)
    elif args.cmd == "compare":
        from magnav_gym.experiments.compare import compare

        if not 2 <= args.trials <= 100_000:
            raise UserInputError(f"--trials {args.trials}: need 2..100000 (at least 2 for the statistics)")
        from magnav_gym.experiments.execution import make_backend

        be = make_backend(args.backend, args.address)
        try:
            compare(tuple(p for p in args.policies.split(",") if p), args.trials, args.seed, args.out,
                    backend=be, overwrite=args.overwrite)
        finally:
            be.shutdown()
    elif args.cmd == "benchmark":
        from magnav_gym.experiments.benchmark import benchmark

        learned = _learned_arg(args.learned)
        if args.trials is not None and not 2 <= args.trials <= 100_000:
            raise UserInputError(f"--trials {args.trials}: need 2..100000")
        from magnav_gym.experiments.execution import make_backend

        be = make_backend(args.backend, args.address)
        try:
            benchmark(learned, suite=args.suite, tasks=args.tasks.split(",") if args.tasks else None,
                      trials=args.trials, quick=args.quick, out=args.out, sweep=not args.no_sweep, backend=be,
                      resume=args.resume, seed=args.seed, overwrite=args.overwrite)
        finally:
            be.shutdown()
    elif args.cmd == "constrained":
        from magnav_gym.experiments.constrained import constrained
        from magnav_gym.experiments.execution import make_backend

        learned = _learned_arg(args.learned)
        be = make_backend(args.backend, args.address)
        try:
            constrained(learned, trials=args.trials, seed=args.seed, quick=args.quick, out=args.out, backend=be,
                        overwrite=args.overwrite)
        finally:
            be.shutdown()
    elif args.cmd == "calibrate":
        from magnav_gym.experiments import calibrate as C

        if args.example:
            print(f"wrote {C.make_example_log(args.example, overwrite=args.overwrite)} (hidden parameters "
                  "beside it)")
        elif args.spec is None:
            raise UserInputError("calibrate: give a spec file (e.g. the shipped example: magnav calibrate "
                                 f"{C.example_spec()}), or --example CSV to write a synthetic log")
        else:
            from magnav_gym.experiments.execution import make_backend

            most = C.SPEC_INT_MAX["bootstrap"]
            if args.bootstrap is not None and args.bootstrap > most:
                raise UserInputError(f"--bootstrap {args.bootstrap}: at most {most} replicates (each is a full refit; "
                                     "20-200 give a 95 % interval)")
            be = make_backend(args.backend, args.address)
            try:
                C.calibrate(C.find_spec(args.spec), out=args.out, bootstrap_replicates=args.bootstrap, backend=be,
                            overwrite=args.overwrite)
            finally:
                be.shutdown()
    elif args.cmd == "tune":
        from magnav_agents.tune import tune_hyperparameters

        tune_hyperparameters(args.algo, space=args.space, trials=args.trials, timesteps=args.timesteps,
                             eval_every=args.eval_every, out=args.out, address=args.address)


def _learned_arg(items) -> dict | None:
    """--learned NAME=PATH (repeatable) as {name: path}; None: the shipped recipes."""
    from magnav_gym.params import UserInputError

    if not items:
        return None
    learned = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise UserInputError(f"--learned {item!r}: use NAME=PATH")
        learned[name] = path
    return learned


if __name__ == "__main__":
    sys.exit(main())
