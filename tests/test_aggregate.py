"""Aggregate statistics on known inputs (IQM, stratified bootstrap, probability of improvement, scores)."""

import numpy as np
import pytest

from magnav_gym.experiments.aggregate import (iqm, mean_ci, normalized_score, probability_of_improvement,
                                              stratified_bootstrap_ci)


def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm(np.arange(1, 9)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert iqm([[1, 100], [2, 3], [4, 5], [6, -50]]) == pytest.approx(3.5)  # pooled: mean of 2..5
    with pytest.raises(ValueError):
        iqm([1.0, np.nan])


def test_normalized_score_maps_random_to_0_and_reference_to_100_in_either_direction():
    np.testing.assert_allclose(normalized_score([10.0, 2.0, 1.0], random_mean=10.0, reference_mean=2.0),
                               [0.0, 100.0, 112.5])  # lower is better: below the reference scores > 100
    np.testing.assert_allclose(normalized_score([0.0, 5.0], random_mean=0.0, reference_mean=5.0), [0, 100])
    with pytest.raises(ValueError):
        normalized_score([1.0], 2.0, 2.0)


def test_stratified_bootstrap_resamples_runs_within_tasks():
    s = np.array([[1.0, 10.0], [1.0, 10.0], [1.0, 10.0]])  # no spread within tasks: a degenerate CI
    est, lo, hi = stratified_bootstrap_ci(s, lambda m: float(m.mean()), reps=200)
    assert est == lo == hi == pytest.approx(5.5)
    rng = np.random.default_rng(0)
    s = rng.normal(0.0, 1.0, (400, 3))
    est, lo, hi = stratified_bootstrap_ci(s, lambda m: float(m.mean()), reps=500)
    half = 1.96 / np.sqrt(1200)  # the CI of a mean of 1200 standard normals
    assert hi - lo == pytest.approx(2 * half, rel=0.15) and lo < est < hi


def test_probability_of_improvement_known_cases():
    y = [np.arange(10.0), np.arange(10.0)]
    better = [[y[0] - 100, y[1] - 100]] * 3  # every trial below every baseline trial
    assert probability_of_improvement(better, y, reps=50)[0] == pytest.approx(1.0)
    same = [[y[0], y[1]]]
    assert probability_of_improvement(same, y, reps=50)[0] == pytest.approx(0.5)  # ties count 1/2
    half = [[np.array([-1.0, 100.0]), np.array([-1.0, 100.0])]]  # beats all of y half the time
    assert probability_of_improvement(half, y, reps=50)[0] == pytest.approx(0.5)


def test_mean_ci_student_t():
    m, lo, hi = mean_ci([1.0, 2.0, 3.0])
    assert m == 2.0 and hi - m == pytest.approx(4.302652729911275 * 1.0 / np.sqrt(3))
    assert np.isnan(mean_ci([1.0])[1])
