"""Run any policy (scripted or learned) on a batch of sampled plants; the same seeds for every policy.

Seeding: ``trial_seeds(seed, n)`` spawns n children of ``SeedSequence(seed)``; trial k's episode seed is
child k's first 32-bit word, and the env turns it into (plant stream, noise stream). So trial k sees the
same perturbed plant, reference and camera noise whichever controller drives it, and re-running trial k
alone (``trial_seeds(seed, n)[k]``) reproduces its row.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import EnvConfig, make_config
from ..envs.vector_env import MagNavVectorEnv
from ..metrics import KEYS
from ..physics import plant as P


def check_seed(seed, what: str = "seed") -> int:
    """A trial-seed root: a non-negative integer (numpy's SeedSequence takes no other)."""
    from ..params import UserInputError

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise UserInputError(f"{what} = {seed!r}: a non-negative integer")
    return int(seed)


def trial_seeds(seed: int, n: int) -> list[int]:
    check_seed(seed)
    return [int(c.generate_state(1)[0]) for c in np.random.SeedSequence(seed).spawn(n)]


@dataclass
class Rollout:
    """Per-trial metrics (arrays (N,)) and, with ``record=True``, per-frame traces (K, N)."""

    metrics: dict[str, np.ndarray]
    seeds: list[int]
    perturbations: list[dict]
    terminated: np.ndarray
    traces: dict[str, np.ndarray] = field(default_factory=dict)
    cost: np.ndarray | None = None  # episode safety cost: the sum of info["cost"] over the episode's steps


MAX_BATCH = 4096  # trials per vector env: larger campaigns run in batches of this size (bounded memory)


def rollout(policy, config: EnvConfig | dict | str | None, seeds: list[int], *, record: bool = False,
            progress: bool = False, desc: str = "", perturbations: list[dict] | None = None) -> Rollout:
    """One episode per seed, in native vector envs of up to ``MAX_BATCH`` plants; the policy gets batched
    observations. Per-trial results do not depend on how the seeds are batched (tested).

    ``perturbations``: per trial, plant values set on top of what the trial's seed draws (its plant
    perturbation, reference and noise stay those of the seed), e.g. a calibration candidate's delays."""
    cfg = make_config(config)
    if perturbations is not None and len(perturbations) != len(seeds):
        raise ValueError(f"{len(perturbations)} perturbations for {len(seeds)} trials")
    if len(seeds) > MAX_BATCH:
        parts = [_rollout(policy, cfg, list(seeds[k:k + MAX_BATCH]), record, progress, desc,
                          None if perturbations is None else perturbations[k:k + MAX_BATCH])
                 for k in range(0, len(seeds), MAX_BATCH)]
        tr = {}
        if record:
            steps = max(p.traces["t"].shape[0] for p in parts)
            pad = lambda a: np.concatenate([a, np.full((steps - a.shape[0],) + a.shape[1:], np.nan)])  # noqa: E731
            tr = {k: np.concatenate([pad(p.traces[k]) for p in parts], axis=1) for k in parts[0].traces}
        return Rollout({k: np.concatenate([p.metrics[k] for p in parts]) for k in KEYS}, list(seeds),
                       [d for p in parts for d in p.perturbations], np.concatenate([p.terminated for p in parts]), tr,
                       np.concatenate([p.cost for p in parts]))
    return _rollout(policy, cfg, list(seeds), record, progress, desc, perturbations)


def _rollout(policy, cfg: EnvConfig, seeds: list[int], record: bool, progress: bool, desc: str,
             extra: list[dict] | None = None) -> Rollout:
    n = len(seeds)
    venv = MagNavVectorEnv(n, cfg)
    opts = policy.reset_options() if hasattr(policy, "reset_options") else None
    obs, info0 = venv.reset(seed=list(seeds), options=opts)
    if extra is not None:  # again with the same seeds (the same draws), plus each trial's values
        for i in range(n):
            mask = np.zeros(n, dtype=bool)
            mask[i] = True
            pert = {**venv.core.perturbation[i], **extra[i]}
            obs, _ = venv.reset(seed=list(seeds), options={**(opts or {}), "reset_mask": mask, "perturbation": pert})
    perts = [dict(venv.core.perturbation[i]) for i in range(n)]
    state = None
    start = np.ones(n, dtype=bool)
    done = np.zeros(n, dtype=bool)
    term_flag = np.zeros(n, dtype=bool)
    out = {k: np.full(n, np.nan) for k in KEYS}
    cost = np.zeros(n)
    traces: dict[str, list] = {k: [] for k in ("t", "x_ref", "x", "x_m", "theta_m", "N", "x_cam", "regime")}
    bar = _progress(venv.core.max_frames, desc) if progress else None
    while not done.all():
        actions, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start[:] = False
        obs, _, term, trunc, info = venv.step(actions)
        cost += np.where(done, 0.0, info["cost"])  # this step counts for an env that ends at it
        if record:
            s = info["state"]
            for k, v in (("t", s[:, P.S_T]), ("x_ref", info["x_ref"]), ("x", s[:, P.S_X]),
                         ("x_m", s[:, P.S_X_M]), ("theta_m", s[:, P.S_THETA_M]), ("N", info["normal_force_max"]),
                         ("x_cam", venv.core.observed_camera()[:, 0]), ("regime", info["regime"])):
                traces[k].append(np.where(done, np.nan, v))
        ended = (term | trunc) & ~done
        if ended.any():
            for k in KEYS:
                out[k][ended] = info["metrics"][k][ended]
            term_flag[ended] = term[ended]
            done |= ended
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    tr = {k: np.stack(v) for k, v in traces.items()} if record else {}
    return Rollout(out, list(seeds), perts, term_flag, tr, cost)


def _progress(total: int, desc: str):
    try:
        from tqdm.auto import tqdm
    except ImportError:  # tqdm is in the rl extra; without it, run silently
        return None
    return tqdm(total=total, desc=desc, leave=False, unit="frame")
