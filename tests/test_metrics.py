"""One metrics module: formulas on known logs, (N,) shapes, and convergence of metrics with the substep."""

import math

import numpy as np
import pytest

from magnav_gym import metrics
from magnav_gym.params import profile, replace
from magnav_gym.physics import plant as P


def _log(rows):
    log = np.zeros((len(rows), 2, len(P.DIAG_FIELDS)))
    for k, (e2, emax, n2, nmax) in enumerate(rows):
        log[k, :, P.D_E2_INT] = e2
        log[k, :, P.D_E_ABS_MAX] = emax
        log[k, :, P.D_N2_INT] = n2
        log[k, :, P.D_N_MAX] = nmax
    log[:, 1] *= 2.0  # second episode: doubled integrals
    return log


def test_formulas_and_shapes():
    T = 0.1
    log = _log([(1e-7, 1e-3, 4e-13, 2e-6), (3e-7, 3e-3, 2e-13, 1e-6)])
    acts = np.zeros((2, 2, 2))
    acts[1, :, 0] = 0.5
    m = metrics.compute(log, T, actions=acts)
    assert set(m) == set(metrics.KEYS)
    assert all(v.shape == (2,) for v in m.values())
    assert m["T"][0] == pytest.approx(0.2)
    assert m["Er"][0] == pytest.approx(math.sqrt(4e-7 / 0.2))
    assert m["Er"][1] == pytest.approx(math.sqrt(8e-7 / 0.2))
    assert m["ErMax"][0] == pytest.approx(3e-3) and m["NMax"][1] == pytest.approx(4e-6)
    assert m["In"][0] == pytest.approx(6e-13)
    assert m["N_rms"][0] == pytest.approx(math.sqrt(6e-13 / 0.2))
    assert m["smoothness"][0] == pytest.approx(0.25 / 2)
    assert np.all(m["In"] <= m["NMax"] ** 2 * m["T"])


def test_single_episode_log_shape_and_bad_log():
    log = _log([(1e-7, 1e-3, 4e-13, 2e-6)])[:, 0]
    m = metrics.compute(log, 0.1)
    assert m["Er"].shape == (1,) and np.isnan(m["smoothness"][0])
    with pytest.raises(ValueError):
        metrics.compute(np.zeros((0, 1, len(P.DIAG_FIELDS))), 0.1)


def _episode_metrics(max_substep, drive="dc", theta=0.0, seconds=6.0):
    """A closed-loop run with a position-only law (MODEL §5.2) on the nominal plant."""
    p = replace(profile("P"), **{"numerics.max_substep": max_substep, "drive.model": drive})
    s = P.initial_state(p, theta0=theta)
    ref = P.reference_array(1, 0.018, 2 * math.pi * 0.25)
    T = p.control_period
    integ = 0.0
    rows = []
    for k in range(int(round(seconds / T))):
        xs = 0.018 * math.sin(2 * math.pi * 0.25 * k * T)
        e = xs - s[0, P.S_X]
        integ += e * T
        s, d = P.plant_step(s, [xs + e + 0.5 * integ, theta], p, ref)
        rows.append(d[0])
    return metrics.compute(np.stack(rows), T)


@pytest.mark.parametrize("drive, theta", [("dc", 0.0), ("dc", math.radians(58)), ("lag", 0.0)])
def test_metrics_converge_when_substep_halved(drive, theta):
    """Default substep 2e-4 s vs 1e-4 s: Er, In, NMax, N_rms change < 1 % (ErMax < 2 %: it hinges on
    single stick events, MODEL §1.15)."""
    a = _episode_metrics(2e-4, drive, theta)
    b = _episode_metrics(1e-4, drive, theta)
    for k in ("Er", "In", "NMax", "N_rms"):
        assert abs(a[k][0] / b[k][0] - 1) < 0.01, k
    assert abs(a["ErMax"][0] / b["ErMax"][0] - 1) < 0.02


def test_prototype_mode1_figures():
    """Position-only law on the nominal plant reproduces MODEL §3.5's prototype (Er 2.57 mm,
    In 4.99e-11 N^2 s, NMax 2.263 uN) within 3 %: a regression check of the whole plant."""
    m = _episode_metrics(2e-4, seconds=12.0)
    assert m["NMax"][0] == pytest.approx(2.263e-6, rel=0.01)
    assert m["In"][0] == pytest.approx(4.99e-11, rel=0.03)
    assert m["Er"][0] == pytest.approx(2.57e-3, rel=0.03)
