"""Non-parametric comparison of controller modes (docs/model.md Sec. 5.6; paper Secs. 2.5-2.6).

Protocol, per metric (Er, ErMax, In, NMax), over the groups (controller modes) of Monte Carlo trials:

1. Kruskal-Wallis H test across all groups (``scipy.stats.kruskal``; Kruskal & Wallis 1952).
2. Two-sided Mann-Whitney U test for every unordered pair of groups
   (``scipy.stats.mannwhitneyu(a, b, alternative="two-sided")``; Mann & Whitney 1947).
3. Holm-Bonferroni step-down correction of the pairwise p-values, per metric, over the pairs
   (Holm 1979).
4. Cliff's delta effect size per pair (Cliff 1993), labelled with the thresholds of Romano et al. (2006).

Conventions:

* ``U`` is the statistic scipy reports for the *first* sample, U_a = #{a_i > b_j} + #{a_i = b_j} / 2, so
  that ``cliffs_delta(a, b) == 2 U_a / (n_a n_b) - 1`` exactly.
* ``cliffs_delta(a, b) > 0`` means values of ``a`` tend to be larger than values of ``b``.
* A pair is ``significant_0.05`` when its Holm-adjusted p-value is < 0.05.
* NaN inputs are rejected (ValueError); remove failed trials before calling, and report how many.

References:
    S. Holm, "A simple sequentially rejective multiple test procedure", Scand. J. Statist. 6:65-70 (1979).
    N. Cliff, "Dominance statistics: ordinal analyses to answer ordinal questions",
        Psychol. Bull. 114(3):494-509 (1993).
    J. Romano, J. D. Kromrey, J. Coraggio, J. Skowronek, "Appropriate statistics for ordinal level data:
        should we really be using t-test and Cohen's d for evaluating group differences on the NSSE and
        other surveys?", Annual meeting of the Florida Association of Institutional Research (2006).
    W. H. Kruskal, W. A. Wallis, "Use of ranks in one-criterion variance analysis", JASA 47:583-621 (1952).
    H. B. Mann, D. R. Whitney, "On a test of whether one of two random variables is stochastically larger
        than the other", Ann. Math. Statist. 18:50-60 (1947).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy import stats as _st

__all__ = ["cliffs_delta", "holm", "compare_groups", "comparison_table", "to_markdown", "magnitude"]

ALPHA = 0.05
SIG_KEY = "significant_0.05"


def _as_sample(x, name: str = "sample", min_size: int = 1) -> np.ndarray:
    """Validate one sample: 1-D, real, NaN-free, at least ``min_size`` values. Returns a float64 copy."""
    arr = np.asarray(x)
    if arr.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array, got shape {arr.shape}")
    if arr.size and not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise ValueError(f"{name}: expected numeric values, got dtype {arr.dtype}")
    if np.iscomplexobj(arr):
        raise ValueError(f"{name}: complex values are not ordered")
    arr = arr.astype(np.float64)
    if arr.size < min_size:
        if arr.size == 0:
            raise ValueError(f"{name}: empty sample (need at least {min_size} values)")
        raise ValueError(f"{name}: {arr.size} value(s), need at least {min_size}")
    n_nan = int(np.isnan(arr).sum())
    if n_nan:
        raise ValueError(f"{name}: contains {n_nan} NaN value(s); drop failed trials before comparing")
    return arr


def cliffs_delta(a, b) -> float:
    """Cliff's delta (Cliff 1993), computed exactly in O((n + m) log(n + m)).

        delta = ( #{(i, j): a_i > b_j} - #{(i, j): a_i < b_j} ) / (n m),     n = |a|, m = |b|

    Ties (a_i == b_j) count as neither > nor <. delta lies in [-1, 1]; delta > 0 means ``a`` tends to be
    larger. With U_a the Mann-Whitney statistic of ``a`` (ties counted 1/2), delta = 2 U_a / (n m) - 1.

    Implementation: sort ``b`` once; for each a_i, ``searchsorted(b, a_i, "left")`` is #{b_j < a_i} and
    ``m - searchsorted(b, a_i, "right")`` is #{b_j > a_i}. Counts are summed in int64 (exact).

    Raises ValueError if either sample is empty, not 1-D, or contains NaN. +-inf are allowed (ordered).
    """
    a = _as_sample(a, "a")
    b = _as_sample(b, "b")
    bs = np.sort(b)
    m = bs.size
    n_b_below = np.searchsorted(bs, a, side="left").astype(np.int64)     # #{b_j < a_i}
    n_b_above = m - np.searchsorted(bs, a, side="right").astype(np.int64)  # #{b_j > a_i}
    gt = int(n_b_below.sum())
    lt = int(n_b_above.sum())
    return (gt - lt) / (a.size * m)


def holm(pvalues) -> np.ndarray:
    """Holm-Bonferroni step-down adjusted p-values (Holm 1979), returned in the input order.

    With the m p-values sorted ascending, p_(1) <= ... <= p_(m), the adjusted values are

        p~_(k) = min(1, max_{j <= k} (m - j + 1) p_(j)),      k = 1..m,

    i.e. monotone non-decreasing in the sorted order and capped at 1. Rejecting H_(k) when p~_(k) < alpha
    is Holm's procedure and controls the family-wise error rate at alpha under arbitrary dependence.
    Tied p-values receive identical adjusted values. Identical to statsmodels'
    ``multipletests(p, method="holm")[1]``.

    Raises ValueError on NaN or values outside [0, 1]. An empty input gives an empty array.
    """
    p = np.asarray(pvalues, dtype=np.float64)
    if p.ndim != 1:
        p = p.ravel()
    if p.size == 0:
        return np.empty(0)
    if np.isnan(p).any():
        raise ValueError("holm: p-values contain NaN")
    if (p < 0).any() or (p > 1).any():
        raise ValueError("holm: p-values must lie in [0, 1]")
    m = p.size
    order = np.argsort(p, kind="stable")
    scaled = (m - np.arange(m)) * p[order]
    adj_sorted = np.minimum(1.0, np.maximum.accumulate(scaled))
    out = np.empty(m)
    out[order] = adj_sorted
    return out


def magnitude(delta) -> str:
    """Verbal size of Cliff's delta after Romano et al. (2006):

        |d| < 0.147 negligible,  |d| < 0.33 small,  |d| < 0.474 medium,  otherwise large.
    """
    d = float(delta)
    if math.isnan(d):
        raise ValueError("magnitude: delta is NaN")
    ad = abs(d)
    if ad < 0.147:
        return "negligible"
    if ad < 0.33:
        return "small"
    if ad < 0.474:
        return "medium"
    return "large"


def _kruskal(groups: list[np.ndarray]) -> tuple[float, float]:
    pooled = np.concatenate(groups)
    if np.all(pooled == pooled[0]):
        # scipy returns NaN (0/0 tie correction) when every value is identical; no evidence of a difference.
        return 0.0, 1.0
    res = _st.kruskal(*groups)
    return float(res.statistic), float(res.pvalue)


def compare_groups(samples: dict[str, np.ndarray], metric: str = "") -> dict:
    """Kruskal-Wallis + pairwise Mann-Whitney U (Holm-corrected) + Cliff's delta for one metric.

    ``samples`` maps group name -> 1-D array (at least 2 groups, each with >= 2 NaN-free values).
    Returns::

        {"metric": metric,
         "kruskal": {"H": float, "p": float},
         "pairs": [{"a", "b", "U", "p", "p_holm", "cliffs_delta", "significant_0.05",
                    "median_a", "median_b", "n_a", "n_b", "magnitude"}, ...]}

    Pairs are all unordered pairs in insertion order (``itertools.combinations`` of the keys: a before b).
    ``U`` and ``p`` come from ``scipy.stats.mannwhitneyu(a, b, alternative="two-sided")`` with scipy's
    default ``method="auto"`` (exact for small tie-free samples, else normal approximation with tie and
    continuity correction); ``U`` is the statistic of ``a``. ``p_holm`` is ``holm`` over this metric's
    pairs; ``significant_0.05`` is ``p_holm < 0.05``. If all values of all groups are identical the
    Kruskal-Wallis result is reported as H = 0, p = 1 (scipy would return NaN).
    All numbers are plain Python floats / bools (JSON-serialisable).
    """
    if not isinstance(samples, dict):
        raise TypeError("samples must be a dict: group name -> 1-D array")
    if len(samples) < 2:
        raise ValueError(f"{metric or 'compare_groups'}: need at least 2 groups, got {len(samples)}")
    label = f"{metric}: " if metric else ""
    groups = {str(k): _as_sample(v, f"{label}group {k!r}", min_size=2) for k, v in samples.items()}
    names = list(groups)

    H, p_kw = _kruskal([groups[k] for k in names])

    pairs = []
    for ka, kb in itertools.combinations(names, 2):
        a, b = groups[ka], groups[kb]
        mw = _st.mannwhitneyu(a, b, alternative="two-sided")
        d = cliffs_delta(a, b)
        pairs.append({
            "a": ka, "b": kb,
            "U": float(mw.statistic), "p": float(mw.pvalue),
            "cliffs_delta": float(d), "magnitude": magnitude(d),
            "median_a": float(np.median(a)), "median_b": float(np.median(b)),
            "n_a": int(a.size), "n_b": int(b.size),
        })
    p_adj = holm([pr["p"] for pr in pairs])
    for pr, pa in zip(pairs, p_adj):
        pr["p_holm"] = float(pa)
        pr[SIG_KEY] = bool(pa < ALPHA)

    return {"metric": metric, "kruskal": {"H": H, "p": p_kw}, "pairs": pairs}


def comparison_table(samples_by_metric: dict[str, dict[str, np.ndarray]]) -> list[dict]:
    """``compare_groups`` for every metric, in insertion order: metric -> (group -> samples).

    Holm correction is applied per metric (over that metric's pairs), not across metrics.
    """
    return [compare_groups(groups, metric=str(metric)) for metric, groups in samples_by_metric.items()]


def _cell(s) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def _fmt_p(p: float) -> str:
    if p == 0.0:
        return "< 1e-300"
    return f"{p:.3g}"


def to_markdown(results: list[dict]) -> str:
    """Markdown table of ``comparison_table`` / ``compare_groups`` results.

    Columns: metric | test/pair | statistic | p | p (Holm) | Cliff's delta. One Kruskal-Wallis row per
    metric followed by one row per pair ("a vs b"); significant pairs (Holm p < 0.05) are marked with
    "*", and the delta column carries the Romano et al. (2006) magnitude label.
    A single ``compare_groups`` dict is accepted as well.
    """
    if isinstance(results, dict):
        results = [results]
    lines = ["| metric | test/pair | statistic | p | p (Holm) | Cliff's delta |",
             "|---|---|---|---|---|---|"]
    for res in results:
        metric = _cell(res.get("metric", ""))
        kw = res["kruskal"]
        lines.append(f"| {metric} | Kruskal-Wallis | H = {kw['H']:.4g} | {_fmt_p(kw['p'])} | - | - |")
        for pr in res["pairs"]:
            star = " *" if pr.get(SIG_KEY) else ""
            d = pr["cliffs_delta"]
            lines.append(
                f"| {metric} | {_cell(pr['a'])} vs {_cell(pr['b'])} | U = {pr['U']:.6g} | {_fmt_p(pr['p'])} "
                f"| {_fmt_p(pr['p_holm'])}{star} | {d:+.3f} ({magnitude(d)}) |")
    return "\n".join(lines) + "\n"
