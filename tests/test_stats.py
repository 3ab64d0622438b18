"""Statistics layer (docs/model.md Sec. 5.6): Cliff's delta, Holm, Kruskal-Wallis / Mann-Whitney comparisons."""

import numpy as np
import pytest
from scipy import stats as st

from magnav_gym.experiments import stats as S


def _brute_delta(a, b):
    gt = sum(1 for x in a for y in b if x > y)
    lt = sum(1 for x in a for y in b if x < y)
    return (gt - lt) / (len(a) * len(b))


def _brute_holm(p):
    """Textbook Holm: sort ascending, adj_(k) = max_{j<=k} min(1, (m-j+1) p_(j)), map back."""
    p = list(p)
    m = len(p)
    order = sorted(range(m), key=lambda i: p[i])
    out = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):  # rank = 0..m-1  ->  factor m - rank
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out


# ------------------------------------------------------------------ Cliff's delta

@pytest.mark.parametrize("a, b, expected", [
    ([1, 2, 3], [1, 2, 3], 0.0),   # gt: (2,1),(3,1),(3,2) = 3; lt: (1,2),(1,3),(2,3) = 3 -> 0/9
    ([4, 5, 6], [1, 2, 3], 1.0),   # all 9 pairs a > b
    ([1, 2, 3], [4, 5, 6], -1.0),  # all 9 pairs a < b
    # (1,2)<, (1,4)<, (3,2)>, (3,4)<, (5,2)>, (5,4)>  -> gt = 3, lt = 3 -> (3-3)/6 = 0
    ([1, 3, 5], [2, 4], 0.0),
    # (2,2)=, (2,1)>, (2,2)=, (2,1)>, (3,2)>, (3,1)>  -> gt = 4, lt = 0 -> 4/6 = 2/3
    ([2, 2, 3], [2, 1], 2.0 / 3.0),
    # a=[1,5], b=[2,3,9]: (1,2)<,(1,3)<,(1,9)<,(5,2)>,(5,3)>,(5,9)< -> gt = 2, lt = 4 -> -2/6 = -1/3
    ([1, 5], [2, 3, 9], -1.0 / 3.0),
])
def test_cliffs_delta_hand_checked(a, b, expected):
    assert S.cliffs_delta(a, b) == pytest.approx(expected, abs=1e-15)
    # antisymmetry
    assert S.cliffs_delta(b, a) == pytest.approx(-expected, abs=1e-15)


def test_cliffs_delta_matches_brute_force_with_ties():
    rng = np.random.default_rng(123)
    for _ in range(20):
        a = rng.integers(0, 8, size=50)   # many ties within and across samples
        b = rng.integers(0, 8, size=70)
        assert S.cliffs_delta(a, b) == pytest.approx(_brute_delta(a, b), abs=1e-15)


def test_cliffs_delta_equals_mann_whitney_relation():
    rng = np.random.default_rng(5)
    a = rng.normal(0.3, 1.0, 137)
    b = rng.normal(0.0, 1.5, 91)
    U = st.mannwhitneyu(a, b, alternative="two-sided").statistic
    assert S.cliffs_delta(a, b) == pytest.approx(2 * U / (a.size * b.size) - 1, abs=1e-12)
    # also with ties (U counts ties as 1/2, delta counts them as 0: the relation still holds)
    ai = rng.integers(0, 5, 60)
    bi = rng.integers(0, 5, 40)
    Ui = st.mannwhitneyu(ai, bi, alternative="two-sided").statistic
    assert S.cliffs_delta(ai, bi) == pytest.approx(2 * Ui / (60 * 40) - 1, abs=1e-12)


def test_cliffs_delta_errors():
    with pytest.raises(ValueError, match="NaN"):
        S.cliffs_delta([1.0, np.nan], [1.0, 2.0])
    with pytest.raises(ValueError, match="NaN"):
        S.cliffs_delta([1.0, 2.0], [np.nan])
    with pytest.raises(ValueError, match="empty"):
        S.cliffs_delta([], [1.0])
    with pytest.raises(ValueError, match="empty"):
        S.cliffs_delta([1.0], [])


# ------------------------------------------------------------------ Holm

def test_holm_hand_checked():
    # sorted: 0.01*3 = 0.03, 0.03*2 = 0.06, 0.04*1 = 0.04 -> running max 0.06; back to input order
    np.testing.assert_allclose(S.holm([0.01, 0.04, 0.03]), [0.03, 0.06, 0.06], rtol=1e-12)
    # sorted: 0.01*2 = 0.02, 0.5*1 = 0.5
    np.testing.assert_allclose(S.holm([0.5, 0.01]), [0.5, 0.02], rtol=1e-12)
    # cap at 1: 0.6*2 = 1.2 -> 1, then max(1, 0.7) = 1
    np.testing.assert_allclose(S.holm([0.7, 0.6]), [1.0, 1.0], rtol=1e-12)
    # single p-value is unchanged
    np.testing.assert_allclose(S.holm([0.2]), [0.2])


def test_holm_properties_against_textbook_loop():
    rng = np.random.default_rng(9)
    for m in (1, 2, 3, 6, 15):
        p = rng.uniform(0, 0.2, m) ** 2
        adj = S.holm(p)
        np.testing.assert_allclose(adj, _brute_holm(p), rtol=1e-12)
        assert np.all(adj >= p) and np.all(adj <= 1.0)
        order = np.argsort(p)
        assert np.all(np.diff(adj[order]) >= 0)  # monotone in the sorted order


def test_holm_errors():
    with pytest.raises(ValueError, match="NaN"):
        S.holm([0.1, np.nan])
    with pytest.raises(ValueError):
        S.holm([0.1, 1.5])


def test_holm_against_statsmodels():
    multitest = pytest.importorskip("statsmodels.stats.multitest")
    rng = np.random.default_rng(3)
    p = rng.uniform(0, 0.1, 7)
    np.testing.assert_allclose(S.holm(p), multitest.multipletests(p, method="holm")[1], rtol=1e-12)


# ------------------------------------------------------------------ magnitude

@pytest.mark.parametrize("d, label", [
    (0.0, "negligible"), (0.146, "negligible"), (-0.146, "negligible"), (0.147, "small"),
    (-0.3, "small"), (0.33, "medium"), (0.47, "medium"), (-0.474, "large"), (1.0, "large"),
])
def test_magnitude(d, label):
    assert S.magnitude(d) == label


# ------------------------------------------------------------------ compare_groups

def _modes(seed=7, n=500):
    rng = np.random.default_rng(seed)
    return {"mode1": rng.normal(2.0, 1.0, n),
            "mode2": rng.normal(1.0, 1.0, n),
            "mode3": rng.normal(0.0, 1.0, n)}


def test_compare_groups_matches_scipy():
    samples = _modes()
    res = S.compare_groups(samples, metric="Er")
    assert res["metric"] == "Er"

    kw = st.kruskal(*samples.values())
    assert res["kruskal"]["H"] == pytest.approx(kw.statistic, rel=1e-12)
    assert res["kruskal"]["p"] == pytest.approx(kw.pvalue, rel=1e-9, abs=1e-300)

    assert [(pr["a"], pr["b"]) for pr in res["pairs"]] == [
        ("mode1", "mode2"), ("mode1", "mode3"), ("mode2", "mode3")]
    ps = []
    for pr in res["pairs"]:
        a, b = samples[pr["a"]], samples[pr["b"]]
        mw = st.mannwhitneyu(a, b, alternative="two-sided")
        assert pr["U"] == pytest.approx(mw.statistic, rel=1e-12)
        assert pr["p"] == pytest.approx(mw.pvalue, rel=1e-9, abs=1e-300)
        assert pr["cliffs_delta"] == pytest.approx(_brute_delta(a, b), abs=1e-12)
        assert pr["median_a"] == pytest.approx(np.median(a))
        assert pr["median_b"] == pytest.approx(np.median(b))
        ps.append(mw.pvalue)
    np.testing.assert_allclose([pr["p_holm"] for pr in res["pairs"]], S.holm(ps), rtol=1e-9, atol=1e-300)

    # clearly separated groups: significant, with large positive delta (a has the larger mean)
    for pr in res["pairs"]:
        assert pr["significant_0.05"] is True
        assert pr["cliffs_delta"] > 0.474
    assert res["kruskal"]["p"] < 1e-10


def test_compare_groups_identical_distributions_mostly_not_significant():
    rng = np.random.default_rng(11)
    n_sig_pairs = 0
    n_sig_kw = 0
    reps = 40
    for _ in range(reps):
        res = S.compare_groups({k: rng.normal(0.0, 1.0, 200) for k in ("m1", "m2", "m3")})
        n_sig_pairs += sum(pr["significant_0.05"] for pr in res["pairs"])
        n_sig_kw += res["kruskal"]["p"] < 0.05
        assert all(abs(pr["cliffs_delta"]) < 0.33 for pr in res["pairs"])
    # Holm controls FWER at 5 %: expect about 2 of 40 families with any rejection; allow some slack
    assert n_sig_pairs <= 6
    assert n_sig_kw <= 6


def test_compare_groups_all_identical_values():
    res = S.compare_groups({"a": np.zeros(5), "b": np.zeros(4)})
    assert res["kruskal"] == {"H": 0.0, "p": 1.0}
    (pr,) = res["pairs"]
    assert pr["cliffs_delta"] == 0.0 and pr["significant_0.05"] is False


def test_compare_groups_errors():
    with pytest.raises(ValueError, match="NaN"):
        S.compare_groups({"mode1": np.array([1.0, np.nan, 2.0]), "mode2": np.array([1.0, 2.0])})
    with pytest.raises(ValueError, match="lonely"):
        S.compare_groups({"mode1": np.array([1.0, 2.0, 3.0]), "lonely": np.array([1.0])})
    with pytest.raises(ValueError, match="lonely"):
        S.compare_groups({"mode1": np.array([1.0, 2.0, 3.0]), "lonely": np.array([])})
    with pytest.raises(ValueError):
        S.compare_groups({"only": np.array([1.0, 2.0])})


# ------------------------------------------------------------------ table / markdown

def test_comparison_table_and_markdown():
    rng = np.random.default_rng(1)
    by_metric = {m: {g: rng.normal(i, 1.0, 30) for i, g in enumerate(("mode1", "mode2", "mode3"))}
                 for m in ("Er", "ErMax", "In", "NMax")}
    table = S.comparison_table(by_metric)
    assert [r["metric"] for r in table] == ["Er", "ErMax", "In", "NMax"]
    assert all(len(r["pairs"]) == 3 for r in table)
    md = S.to_markdown(table)
    header = md.splitlines()[0]
    for col in ("metric", "test/pair", "statistic", "p", "p (Holm)", "Cliff's delta"):
        assert col in header
    for m in ("Er", "ErMax", "In", "NMax"):
        assert f"| {m} |" in md
    for pair in ("mode1 vs mode2", "mode1 vs mode3", "mode2 vs mode3"):
        assert md.count(pair) == 4
    assert md.count("Kruskal-Wallis") == 4
    # header + separator + 4 * (1 KW row + 3 pair rows)
    assert len(md.strip().splitlines()) == 2 + 4 * 4
