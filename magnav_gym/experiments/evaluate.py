"""One evaluator for every controller: ``evaluate(policy, scenario, episodes, seed)`` and ``magnav evaluate``.

Any scripted name (``controllers.POLICIES``: ``mode1``, ``mode2``, ``mode3``, ``mode1-paper``, ...) or the path of a Stable-Baselines3 ``.zip``. Every
policy faces the same sampled plants and noise (``rollout.trial_seeds``). Writes, atomically, per-trial
``trials.csv``, ``summary.md``, ``summary.json`` and ``run.yaml`` (resolved config, versions, seeds).
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from ..config import EnvConfig, make_config, to_dict, write_run_record
from ..controllers import POLICIES, make_policy
from ..fileio import atomic_write_text, discard_unused_outputs, output_dir
from ..metrics import DISPLAY, KEYS, UNITS
from ..params import UserInputError
from .rollout import check_seed, rollout, trial_seeds


def shipped_policies() -> dict[str, Path]:
    """Trained policies shipped in ``agents/policies/<name>/`` (installed as magnav_agents): the model.zip of
    the recipe's shipped (median) seed, ``seeds/seed<k>/model.zip`` named in ``recipe.json``."""
    import json

    from .benchmark import policies_root

    root = policies_root()
    if root is None:
        return {}
    out = {}
    for rec in sorted(root.glob("*/recipe.json")):
        seed = json.loads(rec.read_text()).get("shipped_seed")
        model = rec.parent / "seeds" / f"seed{seed}" / "model.zip"
        if model.is_file():
            out[rec.parent.name] = model
    return out


def policy_env_config(name_or_path: str):
    """The env a learned policy was trained in, if known: ``env.yaml`` beside its model (shipped policies),
    else the resolved config in ``run.yaml`` beside it (``magnav train`` runs). None for scripted names."""
    p = shipped_policies().get(name_or_path, Path(name_or_path))
    if p.is_dir():
        p = p / "model.zip"
    if p.suffix != ".zip" or not p.is_file():
        return None
    if (p.parent / "env.yaml").is_file():
        return p.parent / "env.yaml"
    try:
        from .benchmark import learned_interface

        return learned_interface(p)
    except FileNotFoundError:
        return None


def load_policy(name_or_path: str, config: EnvConfig, allow_pickle: bool = False):
    """A scripted policy by name, a shipped policy by name, or an SB3 model from a ``.zip`` path (with
    the normalisation statistics saved beside it applied to the observations). Nothing in the files is
    executed unless ``allow_pickle`` (see ``magnav_agents.factory.load_agent``)."""
    if name_or_path in POLICIES:
        return make_policy(name_or_path, config)
    shipped = shipped_policies()
    path = shipped.get(name_or_path, Path(name_or_path))
    if path.is_dir() and (path / "model.zip").is_file():
        path = path / "model.zip"
    if path.suffix != ".zip":
        raise UserInputError(f"unknown policy {name_or_path!r}: use one of {sorted(POLICIES) + sorted(shipped)} "
                         "or the path of a Stable-Baselines3 .zip")
    if not path.is_file():
        raise FileNotFoundError(f"policy file {str(path)!r} not found; train one with `magnav train` or "
                                f"use a scripted policy {sorted(POLICIES)}")
    from magnav_agents.factory import load_agent

    _check_trained_config(path, config)
    return load_agent(path, config, allow_pickle=allow_pickle)


def _check_trained_config(path: Path, config: EnvConfig) -> None:
    """A learned policy only makes sense with the action mapping and observation layout it was trained on
    (its ``run.yaml``, when present, says which)."""
    import yaml

    rec = path.parent / "run.yaml"
    if not rec.is_file():
        return
    from ..config import from_dict

    trained = (yaml.safe_load(rec.read_text()) or {}).get("config", {})
    for part in ("action", "observation"):
        have = getattr(config, part)
        if trained.get(part) is None:
            continue
        want = from_dict(type(have), trained[part], part)  # fields added since then take their defaults
        if want != have:
            raise UserInputError(f"{path} was trained with {part} = {to_dict(want)}, but the evaluation env has "
                             f"{part} = {to_dict(have)}: evaluate it with a --config that matches {rec}")


def _rollout_on(backend, policy: str, cfg: EnvConfig, seeds: list[int], allow_pickle: bool):
    from .execution import ordered_map
    from .rollout import Rollout
    from .units import chunks, rollout_unit

    if policy in POLICIES:
        spec = {"kind": "scripted", "name": policy}
    else:
        if allow_pickle:
            raise UserInputError("--allow-pickle evaluations run on the local backend only: drop --backend ray")
        path = shipped_policies().get(policy, Path(policy))
        spec = {"kind": "learned", "path": str(path / "model.zip" if path.is_dir() else path)}
    units = [{"policy": spec, "config": to_dict(cfg), "seeds": c, "first": k}
             for k, c in enumerate(chunks(seeds, 1000))]
    parts = ordered_map(backend, rollout_unit, units)
    return Rollout({k: np.concatenate([p[k] for p in parts]) for k in KEYS}, list(seeds),
                   [d for p in parts for d in p["perturbations"]], np.concatenate([p["terminated"] for p in parts]))


def summarize(metrics: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    out = {}
    for k in KEYS:
        v = np.asarray(metrics[k], dtype=float)
        v = v[np.isfinite(v)]
        out[k] = {"mean": float(v.mean()) if len(v) else math.nan,
                  "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0, "n": int(len(v))}
    return out


def format_summary(name: str, summary: dict) -> str:
    parts = []
    for k in ("Er", "ErMax", "In", "NMax", "N_rms"):
        f, unit = DISPLAY[k]
        s = summary[k]
        if k == "In":
            parts.append(f"In {s['mean']:.3e} ± {s['sd']:.2e} {unit}")
        else:
            parts.append(f"{k} {s['mean'] * f:.3f} ± {s['sd'] * f:.3f} {unit}")
    return f"{name}: " + " | ".join(parts)


def summary_markdown(rows: dict[str, dict]) -> str:
    head = "| policy | " + " | ".join(f"{k} ({DISPLAY[k][1]})" for k in KEYS if k != "T") + " | n |\n"
    head += "|---" * (len(KEYS) + 1) + "|\n"
    lines = []
    for name, s in rows.items():
        cells = []
        for k in KEYS:
            if k == "T":
                continue
            f = DISPLAY[k][0]
            if k == "In":
                cells.append(f"{s[k]['mean']:.3e} ± {s[k]['sd']:.1e}")
            else:
                cells.append(f"{s[k]['mean'] * f:.3f} ± {s[k]['sd'] * f:.3f}")
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {s['Er']['n']} |")
    return head + "\n".join(lines) + "\n"


def trials_csv(r) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    pert_keys = sorted({k for p in r.perturbations for k in p})
    w.writerow(["trial", "seed", "terminated"] + [f"{k} ({UNITS[k]})" for k in KEYS] + pert_keys)
    for i, s in enumerate(r.seeds):
        w.writerow([i, s, int(r.terminated[i])] + [repr(float(r.metrics[k][i])) for k in KEYS]
                   + [repr(r.perturbations[i].get(k, "")) for k in pert_keys])
    return buf.getvalue()


MAX_EPISODES = 100_000


def evaluate_settings(policy, scenario, episodes, seed, config=None, overrides=None) -> dict:
    """What an evaluation's folder records it was made with (``fileio.output_dir``)."""
    return {"policy": str(policy), "scenario": scenario, "episodes": episodes, "seed": seed,
            "config": None if config is None else str(config), "overrides": overrides}


@discard_unused_outputs()
def evaluate(policy: str, scenario: str = "mc", episodes: int = 100, seed: int = 7, out: str | None = None,
             config=None, overrides: dict | None = None, progress: bool = True, quiet: bool = False,
             allow_pickle: bool = False, overwrite: bool = False, backend=None) -> dict:
    """Evaluate ``policy`` on ``episodes`` sampled plants; with ``out``, write the files there (an existing
    non-empty folder is refused unless ``overwrite``; checked before the evaluation runs)."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= MAX_EPISODES:
        raise UserInputError(f"episodes = {episodes!r}: an integer in 1..{MAX_EPISODES}")
    check_seed(seed)
    if out is not None:
        out = str(output_dir(out, "eval", overwrite, command="evaluate",
                             settings=evaluate_settings(policy, scenario, episodes, seed, config, overrides)))
    if config is None:  # a learned policy brings the env it was trained in
        config = policy_env_config(policy)
        cfg = make_config(config, scenario_name=scenario, overrides=overrides)
    else:
        cfg = make_config(config, overrides=overrides)
    pol = load_policy(policy, cfg, allow_pickle=allow_pickle)  # checks the files (and their safety) here
    seeds = trial_seeds(seed, episodes)
    if backend is None or backend.name == "local":
        r = rollout(pol, cfg, seeds, progress=progress, desc=policy)
    else:  # chunks of trials as units on the cluster (per-trial results do not depend on the chunks)
        r = _rollout_on(backend, policy, cfg, seeds, allow_pickle)
    summary = summarize(r.metrics)
    line = format_summary(policy, summary)
    result = {"policy": policy, "scenario": scenario, "episodes": episodes, "seed": seed,
              "summary": summary, "terminated": int(r.terminated.sum())}
    if out:
        d = Path(out)
        d.mkdir(parents=True, exist_ok=True)
        atomic_write_text(d / "trials.csv", trials_csv(r))
        atomic_write_text(d / "summary.md", f"# {policy} on {scenario}, {episodes} episodes, seed {seed}\n\n"
                          + summary_markdown({policy: summary}))
        atomic_write_text(d / "summary.json", json.dumps(result, indent=2))
        extra = {"policy": policy}
        if getattr(pol, "gains", None) is not None:  # a scripted controller: the gains it ran with
            from ..controllers.gains import gains_record

            extra["gains"] = gains_record(pol.gains)
        write_run_record(d, cfg, {"seed": seed, "trial_seeds": seeds}, extra)
    if not quiet:
        print(line)
        if r.terminated.any():
            print(f"  {int(r.terminated.sum())} of {episodes} episodes terminated early (MO lost)")
        if out:
            print(f"wrote {out}/trials.csv, summary.md, summary.json, run.yaml")
    return result
