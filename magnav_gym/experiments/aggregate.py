"""Aggregate statistics across training seeds and tasks, after Agarwal et al., "Deep reinforcement learning
at the edge of the statistical precipice", NeurIPS 2021 (the rliable library).

* ``normalized_score`` -- D4RL-style: 100 (m - m_random) / (m_reference - m_random) per task and metric, with
  a uniform-random policy as 0 and mode 3 as 100 (so > 100 is better than mode 3 whatever the metric's
  direction, as long as the random policy is worse than mode 3).
* ``iqm`` -- interquartile mean: the mean of the middle 50 % of the pooled (runs x tasks) scores
  (``scipy.stats.trim_mean(x, 0.25)``, as ``rliable.metrics.aggregate_iqm``).
* ``stratified_bootstrap_ci`` -- percentile CI of a statistic of a (runs x tasks) matrix, resampling runs
  with replacement independently within each task (rliable's ``StratifiedBootstrap``).
* ``probability_of_improvement`` -- P(X < Y) for a lower-is-better metric, from the Mann-Whitney U
  statistic per task (ties count 1/2), averaged over tasks and over the runs of X: rliable's definition
  with the scripted baseline's per-trial metrics as its runs.

Why not rliable itself at run time: its latest release (1.2.0) requires ``arch < 8``, and arch 7 fails to
import next to pandas 3 (``deprecate_kwarg() missing ... 'new_arg_name'``); it installs and imports with
pandas < 3. So the package does not depend on it: the formulas above are a few lines each, tests check
them on known inputs, and ``tests/test_contracts.py::test_aggregates_agree_with_rliable`` checks them
against rliable itself (the ``rliable`` extra, part of ``dev``, pins pandas < 3): the IQM and the
probability of improvement to 1e-12, the bootstrap CI to Monte Carlo error.
"""

from __future__ import annotations

import numpy as np
from scipy import stats as _st


def normalized_score(metric, random_mean: float, reference_mean: float) -> np.ndarray:
    """100 (m - random) / (reference - random) for an array of metric values (any direction)."""
    den = reference_mean - random_mean
    if not np.isfinite(den) or den == 0.0:
        raise ValueError(f"normalized_score: reference ({reference_mean}) and random ({random_mean}) means "
                         "must be finite and differ")
    return 100.0 * (np.asarray(metric, dtype=float) - random_mean) / den


def iqm(scores) -> float:
    """Interquartile mean of all values (NaN-free)."""
    x = np.asarray(scores, dtype=float).ravel()
    if x.size == 0 or np.isnan(x).any():
        raise ValueError("iqm: needs a non-empty NaN-free array")
    return float(_st.trim_mean(x, 0.25))


def stratified_bootstrap_ci(scores, statistic=iqm, reps: int = 2000, alpha: float = 0.05,
                            seed: int = 0) -> tuple[float, float, float]:
    """(point estimate, low, high) of ``statistic`` of a (runs, tasks) matrix; runs resampled within tasks."""
    s = np.asarray(scores, dtype=float)
    if s.ndim != 2 or s.shape[0] < 1:
        raise ValueError(f"stratified_bootstrap_ci: scores must be (runs, tasks), got {s.shape}")
    rng = np.random.default_rng(seed)
    n, t = s.shape
    cols = np.arange(t)
    est = np.empty(reps)
    for k in range(reps):
        idx = rng.integers(0, n, size=(n, t))
        est[k] = statistic(s[idx, cols])
    lo, hi = np.percentile(est, [100 * alpha / 2, 100 * (1 - alpha / 2)])
    return float(statistic(s)), float(lo), float(hi)


def _p_less(x: np.ndarray, y: np.ndarray) -> float:
    """P(X < Y) + P(X = Y) / 2 for independent draws of two samples (Mann-Whitney U of y over x / n m)."""
    u = _st.mannwhitneyu(y, x, alternative="two-sided", method="asymptotic").statistic
    return float(u / (x.size * y.size))


def probability_of_improvement(x_runs, y_by_task, reps: int = 2000, alpha: float = 0.05,
                               seed: int = 0) -> tuple[float, float, float]:
    """P(X improves on Y) for a lower-is-better metric, averaged over tasks and runs of X, with a
    stratified bootstrap CI over the runs of X.

    x_runs: list over runs of X of lists over tasks of per-trial arrays; y_by_task: per task, an array.
    """
    n_runs, n_tasks = len(x_runs), len(y_by_task)
    if n_runs == 0 or any(len(r) != n_tasks for r in x_runs):
        raise ValueError("probability_of_improvement: x_runs must be runs x tasks")
    p = np.array([[_p_less(np.asarray(x_runs[i][j], float), np.asarray(y_by_task[j], float))
                   for j in range(n_tasks)] for i in range(n_runs)])
    return stratified_bootstrap_ci(p, lambda m: float(np.mean(m)), reps, alpha, seed)


def mean_ci(values, alpha: float = 0.05) -> tuple[float, float, float]:
    """Mean and its Student-t CI over a few values (e.g. per-seed means); a single value has no CI."""
    v = np.asarray(values, dtype=float)
    m = float(v.mean())
    if v.size < 2:
        return m, float("nan"), float("nan")
    half = float(_st.t.ppf(1 - alpha / 2, v.size - 1) * v.std(ddof=1) / np.sqrt(v.size))
    return m, m - half, m + half
