"""Reference kinds and families: closed forms, bounds, determinism under seed, and the plant's in-frame
interpolation of shapes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from magnav_gym.config import make_config
from magnav_gym.params import ParameterError
from magnav_gym.physics import plant as P
from magnav_gym.physics.reference import SHAPE0, as_row, reference_values, shape_at
from magnav_gym.scenarios import FAMILIES, SCENARIOS, TEST_FAMILIES, TRAIN_FAMILIES, ScenarioParams, build_row

T = np.linspace(0.0, 12.0, 24001)


def _num_deriv(x, t):
    return np.gradient(x, t)


@pytest.mark.parametrize("shape", [
    ("step", 1.0, 2.0, 0.012, 0.0),
    ("ramp", 0.5, 6.0, -0.008, 0.7),
    ("chirp", 0.02, 0.5, 0.12, 0.3),
    ("triangle", 0.015, 1.1, 0.4, 0.05),
])
def test_shape_speed_is_the_derivative_of_its_position(shape):
    x, v = reference_values(build_row(0.0, [], [shape]), T)
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(v))
    dv = _num_deriv(x, T)
    # central differences on a 0.5 ms grid: error ~ h^2 x''' / 6
    np.testing.assert_allclose(v[1:-1], dv[1:-1], atol=2e-5 * max(1.0, np.abs(v).max() / 0.01))


def test_step_ramp_triangle_chirp_closed_form_values():
    # step: starts flat, ends at D, midpoint D/2 with peak speed 15 D / (8 T)
    assert shape_at(1, 1.0, 2.0, 0.01, 0.0, 0.5) == (0.0, 0.0)
    assert shape_at(1, 1.0, 2.0, 0.01, 0.0, 9.0) == (0.01, 0.0)
    x, v = shape_at(1, 1.0, 2.0, 0.01, 0.0, 2.0)
    assert x == pytest.approx(0.005) and v == pytest.approx(15 * 0.01 / 16)
    # ramp: cruise speed v between t0 + tau and t1 - tau, distance v (t1 - t0 - tau)
    _, v = shape_at(2, 1.0, 5.0, 0.01, 0.5, 3.0)
    assert v == pytest.approx(0.01)
    x, v = shape_at(2, 1.0, 5.0, 0.01, 0.5, 20.0)
    assert x == pytest.approx(0.01 * 3.5) and v == 0.0
    # triangle: peak A; constant speed 2 A w / (pi c) away from the reversals
    x, _ = reference_values(build_row(0.0, [], [("triangle", 0.015, 1.0, 0.0, 0.05)]), T)
    assert np.abs(x).max() == pytest.approx(0.015, rel=1e-4)
    # chirp: instantaneous frequency w0 + beta t
    x, v = shape_at(3, 0.02, 0.5, 0.1, 0.0, 2.0)
    ph = 0.5 * 2.0 + 0.05 * 4.0
    assert x == pytest.approx(0.02 * math.sin(ph)) and v == pytest.approx(0.02 * 0.7 * math.cos(ph))


@pytest.mark.parametrize("name", FAMILIES + ("train_mix",))
def test_families_start_at_zero_stay_bounded_and_are_deterministic(name):
    sc = SCENARIOS[name]
    t = np.linspace(0, sc.horizon, 2401)
    rows_a = [sc.sample(np.random.default_rng(s)) for s in range(40)]
    rows_b = [sc.sample(np.random.default_rng(s)) for s in range(40)]
    for a, b in zip(rows_a, rows_b):
        np.testing.assert_array_equal(a, b)  # same seed, same reference
        x, v = reference_values(a, t)
        assert abs(x[0]) < 1e-12
        assert np.abs(x).max() <= sc.bound * (1 + 1e-4)  # enforced on a 10 ms grid
        assert np.abs(v).max() < 0.1  # below the drive's 0.12 m/s
        assert np.ptp(x) > 1e-3  # it moves
    assert len({r.tobytes() for r in rows_a}) == 40  # and differs between seeds
    fams = {sc.family_of(r) for r in rows_a}
    assert fams == set(sc.families)


def test_family_parameters_are_respected():
    rng = np.random.default_rng(0)
    sc = SCENARIOS["point_to_point"]
    for _ in range(50):
        row = sc.sample(rng)
        kinds = row[SHAPE0::5]
        k = int(np.count_nonzero(kinds))
        assert k >= 1 and np.all(kinds[:k] == 1) and np.all(kinds[k:] == 0)
        t0 = row[SHAPE0 + 1: SHAPE0 + 5 * k: 5]
        dur = row[SHAPE0 + 2: SHAPE0 + 5 * k: 5]
        assert np.all((dur >= 0.6) & (dur <= 3.0))
        assert np.all(np.diff(t0) >= dur[:-1] + 0.3 - 1e-12)  # moves separated by dwells
    sc = SCENARIOS["transit"]
    for _ in range(50):
        row = sc.sample(rng)
        x, v = reference_values(row, np.linspace(0, sc.horizon, 1201))
        assert abs(x[-1]) < 1e-9  # out and back
        assert 0.015 * 0.999 <= np.abs(x).max() <= 0.035 + 1e-12


def test_train_and_test_families_are_disjoint_and_cover_the_paper_settings():
    assert not set(TRAIN_FAMILIES) & set(TEST_FAMILIES)
    assert set(TRAIN_FAMILIES) | set(TEST_FAMILIES) == set(FAMILIES)
    sine = ScenarioParams().family.sine
    for preset in ("mc", "sim", "bench"):  # the paper's three references are sines of the sine family
        s = SCENARIOS[preset]
        assert sine.amplitude[0] <= abs(s.amplitude) <= sine.amplitude[1]
        assert sine.omega[0] <= s.omega <= sine.omega[1]


def test_bad_scenarios_are_refused():
    with pytest.raises(ParameterError, match="unknown family"):
        ScenarioParams(kind="family", families=("zigzag",)).validate()
    with pytest.raises(ParameterError, match="unknown kind"):
        ScenarioParams(kind="shapes", shapes=(("wiggle", 0, 0, 0, 0),)).validate()
    with pytest.raises(ValueError, match="SineFamily.omega.*low <= high"):
        make_config(overrides={"scenario.family.sine.omega": [2.0, 1.0]})
    with pytest.raises(ValueError, match="reference row"):
        as_row(np.zeros(7))


def test_plant_integrates_shaped_references_like_the_exact_reference():
    """The plant's in-frame Hermite interpolant of the shapes gives the same error integral as the exact
    reference evaluated on the substep grid (magnet parked 50 mm away: the MO rests at x = 0, e = x*)."""
    p = make_config().plant
    rows = np.stack([build_row(0.0, [(0.01, 1.3, 0.2)], [("step", 0.4, 0.9, 0.01, 0.0),
                                                         ("chirp", 0.012, 0.6, 0.2, 0.0)]),
                     build_row(0.0, [], [("triangle", 0.02, 1.4, 0.0, 0.03), ("ramp", 0.2, 3.0, 0.01, 0.5)])])
    state = P.initial_state(p, 2, x_m0=0.05)
    h, n_sub = p.substep, p.substeps
    e2_plant = np.zeros(2)
    e2_exact = np.zeros(2)
    t = 0.0
    for _ in range(90):
        state, diag = P.plant_step(state, [0.05, 0.0], p, rows)
        e2_plant += diag[:, P.D_E2_INT]
        ts = t + h * np.arange(1, n_sub + 1)
        for i in range(2):
            x, _ = reference_values(rows[i], ts)
            e2_exact[i] += np.sum(x ** 2) * h
        t += n_sub * h
    assert np.all(state[:, P.S_X] == 0.0)
    np.testing.assert_allclose(e2_plant, e2_exact, rtol=1e-6)
