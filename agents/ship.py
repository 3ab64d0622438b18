"""Ship a multi-seed training recipe as a shipped policy: ``python -m magnav_agents.ship RUN_DIR NAME``.

RUN_DIR is the output of ``magnav train --seeds ...`` (``recipe.json`` and ``seed<k>/``). For every seed the
inference files are copied to ``agents/policies/NAME/seeds/seed<k>/``: ``model.zip`` (weights; loaded without
unpickling), ``vecnormalize.json``, ``env.yaml`` (the resolved training env), ``run.yaml`` (versions,
command line), ``train.json`` (timing), ``curve.csv`` (training-time evaluations) and, for PPO-Lagrangian,
``lagrangian.csv`` (the multiplier and episode cost per rollout).

The shipped seed is the median one, chosen before any benchmark is run and on the training distribution
only: each seed runs 100 episodes of its own training env on seeds that neither training (12345) nor the
benchmark (7) use, scored by the mean reward per step without the action-rate term,
-w_e (Er / e_s)^2 - w_N (N_rms / N_s)^2 with the recipe's weights (whatever its tracking power); the seed
with the median score is the shipped one (what ``--policy NAME`` loads). ``recipe.json`` records every seed,
its score and the choice. A folder that already holds a shipped recipe is replaced only with ``--replace``;
a non-empty folder without one is refused; every seed is checked and scored before anything is written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import yaml

from magnav_gym.fileio import atomic_write_bytes, atomic_write_text
from magnav_gym.params import UserInputError

SELECTION_SEED = 2024
SELECTION_EPISODES = 100
FILES = ("model.zip", "vecnormalize.json", "run.yaml", "train.json", "curve.csv")
OPTIONAL_FILES = ("lagrangian.csv",)  # the multiplier and episode costs of a PPO-Lagrangian run


def selection_score(model: Path, episodes: int = SELECTION_EPISODES) -> float:
    from magnav_gym.config import make_config
    from magnav_gym.experiments.rollout import rollout, trial_seeds

    from .factory import load_agent

    rec = yaml.safe_load((model.parent / "run.yaml").read_text())
    cfg = make_config(rec["config"])
    r = rollout(load_agent(model, cfg), cfg, trial_seeds(SELECTION_SEED, episodes))
    w = cfg.reward
    per_step = (r.metrics["Er"] / w.error_scale) ** 2 * w.tracking_weight + \
        w.normal_weight * (r.metrics["N_rms"] / w.normal_scale) ** 2
    return -float(np.mean(per_step))


SUITES = ("benchmark", "constrained")  # which evaluation a recipe is for (magnav benchmark / magnav constrained)


def ship(run_dir: str | Path, name: str, dest: str | Path | None = None, suite: str = "benchmark",
         replace: bool = False) -> Path:
    """Copy the seeds of ``run_dir`` to ``dest`` (default ``agents/policies/NAME``) and choose the shipped one.
    A destination that already holds a shipped recipe is replaced only with ``replace=True``; its seeds that
    the new recipe lacks are removed then (the files ship writes there; a folder left empty too), so the
    folder never mixes two recipes. A non-empty destination without recipe.json was not written by ship and
    is refused, with or without ``replace``: nothing there is deleted or overwritten."""
    if suite not in SUITES:
        raise ValueError(f"suite {suite!r}: one of {SUITES}")
    run = Path(run_dir)
    if not (run / "recipe.json").is_file():
        raise FileNotFoundError(f"{run / 'recipe.json'} not found: run `magnav train --seeds ... --out {run}` first")
    rec = json.loads((run / "recipe.json").read_text())
    root = Path(dest) if dest else Path(__file__).resolve().parent / "policies" / name
    if (root / "recipe.json").is_file():
        if not replace:
            raise FileExistsError(f"{root} already holds a shipped recipe: pass --replace to replace it "
                                  "(the git history keeps the old one), or --dest for a new folder")
    elif root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise FileExistsError(f"{root} is not empty and holds no shipped recipe (no recipe.json), so what is in it "
                              "was not written by ship: pass a new or empty --dest (nothing there is replaced)")
    # Check and score every seed before anything is written, so a missing file or a model that does not
    # load leaves the destination as it was.
    scores = {}
    for s in rec["seeds"]:
        src = run / f"seed{s}"
        for f in FILES:
            if not (src / f).is_file():
                raise FileNotFoundError(f"{src / f} missing: was seed {s} trained to the end?")
        scores[s] = selection_score(src / "model.zip")
        print(f"seed {s}: selection score {scores[s]:.4f}")
    keep = {f"seed{s}" for s in rec["seeds"]}
    for folder in (root / "seeds").glob("seed*"):  # the replaced recipe's seeds that this one lacks
        if folder.name in keep or not folder.is_dir():
            continue
        for f in FILES + OPTIONAL_FILES + ("env.yaml",):  # the files ship writes; anything else stays
            (folder / f).unlink(missing_ok=True)
        if not any(folder.iterdir()):
            folder.rmdir()
    for s in rec["seeds"]:
        src = run / f"seed{s}"
        dst = root / "seeds" / f"seed{s}"
        for f in FILES + tuple(f for f in OPTIONAL_FILES if (src / f).is_file()):
            atomic_write_bytes(dst / f, (src / f).read_bytes())
        cfg = yaml.safe_load((src / "run.yaml").read_text())["config"]
        atomic_write_text(dst / "env.yaml", "# The resolved env this seed was trained in (magnav train wrote it "
                          "to run.yaml).\n" + yaml.safe_dump(cfg, sort_keys=False))
    order = sorted(scores, key=lambda k: scores[k])
    median = order[(len(order) - 1) // 2]  # the lower median for an even count
    out = {"name": name, "algo": rec["algo"], "seeds": rec["seeds"], "shipped_seed": median, "suite": suite,
           "selection": {"rule": "median of the seeds' selection scores (agents/ship.py)",
                         "episodes": SELECTION_EPISODES, "trial_seed": SELECTION_SEED,
                         "scores": {str(k): v for k, v in scores.items()}},
           "training": {k: _relative(rec.get(k)) for k in ("config", "env_config", "timesteps",
                                                            "wall_seconds_per_seed")}}
    atomic_write_text(root / "recipe.json", json.dumps(out, indent=2) + "\n")
    print(f"shipped {name}: median seed {median} -> {root}")
    return root


def _relative(v):
    """A path inside the repository as a repository-relative path (no machine paths in provenance)."""
    repo = Path(__file__).resolve().parent.parent
    if isinstance(v, str) and Path(v).is_absolute():
        try:
            return str(Path(v).resolve().relative_to(repo))
        except ValueError:
            return v
    return v


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", help="output folder of `magnav train --seeds ...`")
    ap.add_argument("name", help="policy name (folder under agents/policies/)")
    ap.add_argument("--dest", default=None, help="destination folder (default agents/policies/NAME)")
    ap.add_argument("--replace", action="store_true",
                    help="replace the recipe already shipped in the destination (refused otherwise)")
    ap.add_argument("--suite", default="benchmark", choices=SUITES,
                    help="the evaluation the recipe is for: magnav benchmark (general tracking) or magnav "
                         "constrained (MagNav-LowLoad-v0)")
    args = ap.parse_args(argv)
    try:
        ship(args.run_dir, args.name, args.dest, args.suite, replace=args.replace)
    except (FileExistsError, FileNotFoundError, UserInputError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
