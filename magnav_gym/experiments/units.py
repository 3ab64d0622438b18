"""Work units of the experiments: pure, top-level functions of plain-data descriptions, run by any backend
of ``execution.py`` (in this process or as Ray tasks) and returning plain arrays.

A policy is described by a dict: ``{"kind": "scripted", "name": "mode3", "kwargs": {...}}``,
``{"kind": "random", "seed": 7}`` or ``{"kind": "learned", "path": ".../model.zip"}``; an env by the plain
form of its ``EnvConfig`` (``config.to_dict``).
"""

from __future__ import annotations

import numpy as np

from ..metrics import KEYS


def make_unit_policy(spec: dict, config):
    from ..controllers import RandomPolicy, make_policy

    kind = spec["kind"]
    if kind == "scripted":
        kw = {k: (np.asarray(v) if isinstance(v, list) else v) for k, v in (spec.get("kwargs") or {}).items()}
        return make_policy(spec["name"], config, **kw)
    if kind == "random":
        return RandomPolicy(config, seed=int(spec.get("seed", 0)))
    if kind == "learned":
        from magnav_agents.factory import load_agent

        return load_agent(spec["path"], config)
    raise ValueError(f"unknown policy kind {kind!r}")


def rollout_unit(unit: dict) -> dict:
    """``{"policy", "config", "seeds", "record"?}`` -> per-trial metrics (and traces with record)."""
    from ..config import make_config
    from .rollout import rollout

    cfg = make_config(unit["config"])
    r = rollout(make_unit_policy(unit["policy"], cfg), cfg, list(unit["seeds"]), record=bool(unit.get("record")))
    out = {k: np.asarray(r.metrics[k], dtype=float) for k in KEYS}
    out["terminated"] = np.asarray(r.terminated, dtype=bool)
    out["cost"] = np.asarray(r.cost, dtype=float)
    out["seeds"] = np.asarray(r.seeds, dtype=np.int64)
    out["perturbations"] = list(r.perturbations)
    if unit.get("record"):
        out["traces"] = {k: np.asarray(v) for k, v in r.traces.items()}
    return out


def chunks(seq, size: int) -> list:
    return [list(seq[k:k + size]) for k in range(0, len(seq), size)]
