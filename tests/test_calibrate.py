"""``magnav calibrate``: the log format, the replay, and recovery of hidden parameters from a synthetic log."""

import json
import math

import numpy as np
import pytest

from magnav_gym.experiments import calibrate as C
from magnav_gym.params import UserInputError
from tiny_configs import replaced


def test_the_replay_of_the_true_parameters_reproduces_the_log_exactly():
    log = C.read_log(C.example_spec().parent / "example_log.csv")
    hidden = C.EXAMPLE_HIDDEN
    spec = C.load_spec(C.example_spec())
    names = [k for k in hidden if k != "sensor.latency_frames"] + [C.X0]
    sim = C.replay(C.base_plant(spec), names, np.array([[hidden[k] for k in names[:-1]] + [0.0]]), log)
    r = C.residuals(sim, log, hidden["sensor.latency_frames"], np.array([5e-5, 1e-5, 1e-3]))
    assert np.all(r[0, log.frames:] == 0.0)  # encoders: the same plant step as the env, bit for bit
    assert 0.8 < np.mean(r[0, :log.frames] ** 2) < 1.2  # the camera: only its noise (sigma 5e-5 m) is left


@pytest.mark.slow
def test_hidden_parameters_are_recovered_and_the_blind_one_is_reported(fitted_example):
    log, out = fitted_example
    rep = json.loads((out / "calibration.json").read_text())
    p = rep["parameters"]
    hidden = C.EXAMPLE_HIDDEN
    assert rep["latency"]["value"] == hidden["sensor.latency_frames"] and rep["latency"]["identified"] == "yes"
    # the hidden set (friction, rolling resistance, drive coupling, latency): within 5 %, latency exact
    for k in ("contact.rolling_k0", "drive.coupling"):
        err = abs(p[k]["value"] / hidden[k] - 1.0)
        assert p[k]["identified"] == "yes" and err < 0.05, (k, p[k], err)
    # the drag coefficient, freed as well: this log pins it only to ~6 % (1 sd; 12 noise realisations: RMS
    # error 7.6 %), so it must come out within 3 of its own standard deviations, and that std must say so
    k = "fluid.drag_coefficient"
    err = abs(p[k]["value"] / hidden[k] - 1.0)
    assert 0.02 < p[k]["rel_std"] < 0.1 and err < 3 * p[k]["rel_std"], (k, p[k], err)
    # Profile P's MO rolls and never slides: k_frD does not act, and the fit must say so
    assert p["contact.dynamic_friction"]["identified"] == "no" and p["contact.dynamic_friction"]["std"] is None
    assert p["contact.dynamic_friction"]["range_scan"]["acts"] is False  # nowhere in its bounds
    assert 0.5 < rep["chi2_per_dof"] < 1.5 or rep["residual_rms"]["x_cam"] < 1.2 * 5e-5
    for f in ("report.md", "residuals.csv", "fit.png", "calibrated.yaml", "run.yaml"):
        assert (out / f).stat().st_size > 100


@pytest.mark.slow
def test_a_secondary_basin_of_the_coupling_does_not_capture_the_fit(tmp_path):
    """Episode seed 0's log: the drive's response makes chi2 multimodal in the coupling and DE ends in the
    basin near 1.36 (with one polish from DE's best the fit stayed there, 60 % off). With two polish starts
    only, DE's best and the encoder-basin start (before that start existed, DE's best and the spec's
    start point: the fit ended at 1.36), the fit finds the hidden 0.85 and reports the other minimum. The
    encoder start's DE ran over the one parameter the encoders respond to."""
    log = C.make_example_log(tmp_path / "log0.csv", seed=0)
    spec = tmp_path / "spec.yaml"
    spec.write_text(replaced(C.example_spec().read_text(), "log: example_log.csv", f"log: {log}") + "polish_starts: 2\n")
    rep = json.loads((C.calibrate(spec, out=tmp_path / "fit", quiet=True, progress=False)
                      / "calibration.json").read_text())
    assert rep["optimiser"]["de_chi2"] > rep["chi2"] + 10.0  # DE alone was in the wrong basin
    assert rep["parameters"]["drive.coupling"]["value"] == pytest.approx(0.85, rel=0.01)
    assert any(abs(m["values"]["drive.coupling"] - 1.36) < 0.02 for m in rep["minima"][1:])
    enc = rep["optimiser"]["encoder_start"]
    assert list(enc) == ["drive.coupling"] and enc["drive.coupling"] == pytest.approx(0.85, rel=0.01)


@pytest.mark.slow
def test_the_bootstrap_refits_synthetic_logs_reproducibly(tmp_path):
    """Each replicate is the fit's replay plus fresh noise, refitted; replicate b's noise is fixed by the seed.
    (The first 5 s of the example log and a small search keep it quick; the method is the same.)"""
    spec = _tiny_spec(tmp_path, extra="polish_starts: 2\nbootstrap: 2\n")
    out = C.calibrate(spec, out=tmp_path / "fit", quiet=True, progress=False)
    rep = json.loads((out / "calibration.json").read_text())
    assert rep["bootstrap"]["replicates"] == 2 and rep["latency"]["bootstrap_same"] == 1.0
    k = rep["parameters"]["contact.rolling_k0"]
    assert k["bootstrap"]["ci95"][0] <= k["value"] * 1.01 and k["bootstrap"]["ci95"][1] >= k["value"] * 0.99
    assert k["bootstrap"]["std"] > 0 and "bootstrap 95 %" in (out / "report.md").read_text()
    names = [f.param for f in C.load_spec(spec).free if not f.integer] + [C.X0]
    fitted = rep["parameters"] | rep["nuisance"]
    unit = {"spec": str(spec), "x_fit": [fitted[n]["value"] for n in names], "latency": 2,
            "rms": [5e-5, 1e-9, 1e-9], "replicate": 1, "replicates": 2,
            "overrides": {"popsize": 4, "maxiter": 2, "polish_starts": 1}}
    again = C._bootstrap_unit(unit)
    assert again == C._bootstrap_unit(unit) and again != C._bootstrap_unit(unit | {"replicate": 0})


@pytest.mark.slow
def test_the_calibrated_config_is_an_env_config(fitted_example):
    import gymnasium as gym

    _, out = fitted_example
    env = gym.make("MagNav-v0", config=str(out / "calibrated.yaml"))
    env.reset(seed=0)
    plant = env.unwrapped.config.plant
    rep = json.loads((out / "calibration.json").read_text())
    assert plant.contact.rolling_k0 == pytest.approx(rep["parameters"]["contact.rolling_k0"]["value"])
    assert plant.sensor.latency_frames == rep["latency"]["value"]


@pytest.mark.parametrize("text, match", [
    ("base: tasks/bench.yaml\nlog: x.csv\nfree: []\n", "no free parameters"),
    ("base: tasks/bench.yaml\nlog: x.csv\nfree:\n  - {param: contact.nosuch, lower: 0, upper: 1}\n", "not a plant field"),
    ("base: tasks/bench.yaml\nlog: x.csv\nfree:\n  - {param: contact.rolling_k0, lower: 2, upper: 1}\n", "lower < upper"),
    ("base: tasks/bench.yaml\nlog: x.csv\nfree:\n  - {param: contact.dynamic_friction, lower: 0.1, upper: 0.4}\n",
     "not a valid plant"),
    ("base: tasks/bench.yaml\nlog: x.csv\nfrees: []\n", "unknown key"),
    ("base: tasks/bench.yaml\nlog: x.csv\nfree:\n  - {param: contact.rolling_k0, lower: 1.0e-5, upper: 2.0e-4}\n"
     "bootstrap: -2\n", "bootstrap = -2: an integer >= 0"),
    ("base: tasks/bench.yaml\nlog: x.csv\nfree:\n  - {param: contact.rolling_k0, lower: 1.0e-5, upper: 2.0e-4}\n"
     "bootstrap: 1\n", "at least 2 replicates"),
    ("base: tasks/bench.yaml\nlog: x.csv\nfree:\n  - {param: contact.rolling_k0, lower: 1.0e-5, upper: 2.0e-4}\n"
     "polish_starts: 0\n", "polish_starts = 0: an integer >= 1"),
])
def test_bad_specs_are_refused_with_the_reason(tmp_path, text, match):
    from magnav_gym.config import ConfigError

    f = tmp_path / "s.yaml"
    f.write_text(text)
    with pytest.raises((ConfigError, UserInputError), match=match):
        C.load_spec(f)


def test_bad_logs_are_refused_with_the_reason(tmp_path):
    good = (C.example_spec().parent / "example_log.csv").read_text().splitlines()
    cases = {"missing": [replaced(good[1], "theta_cmd", "theta")] + good[2:5],
             "nonfinite": good[1:3] + [good[3].replace(good[3].split(",")[1], "nan", 1)],
             "time": good[1:3] + [good[2]]}
    for name, lines in cases.items():
        f = tmp_path / f"{name}.csv"
        f.write_text("\n".join(lines) + "\n")
        with pytest.raises(UserInputError, match={"missing": "missing", "nonfinite": "non-finite",
                                                   "time": "camera period"}[name]):
            C.read_log(f)
    with pytest.raises(FileNotFoundError):
        C.read_log(tmp_path / "nope.csv")
    assert math.isfinite(C.read_log(C.example_spec().parent / "example_log.csv").t[-1])


def _tiny_spec(tmp_path, frames=150, extra=""):
    """The shipped example spec on the first ``frames`` frames of its log with a small search (the same method,
    seconds instead of a full fit)."""
    import dataclasses

    full = C.read_log(C.example_spec().parent / "example_log.csv")
    short = C.RunLog(*(a[:frames] for a in dataclasses.astuple(full)[:5]), full.x_ref[:frames])
    log = C.write_log(tmp_path / "short.csv", short)
    text = replaced(C.example_spec().read_text(), "log: example_log.csv", f"log: {log}")
    spec = tmp_path / "spec.yaml"
    spec.write_text(replaced(replaced(text, "popsize: 10", "popsize: 4"), "maxiter: 30", "maxiter: 3") + extra)
    return spec


def test_cli_finds_the_shipped_example_and_asks_for_a_spec(capsys):
    from magnav_gym.cli import main

    assert C.find_spec("calibration/example.yaml") == C.example_spec()  # shipped files are found from any folder
    assert main(["calibrate"]) == 2 and "example.yaml" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_fits_a_tiny_spec_and_prints_the_table(tmp_path, capsys):
    from magnav_gym.cli import main

    spec = _tiny_spec(tmp_path, extra="polish_starts: 1\n")
    assert main(["calibrate", str(spec), "--out", str(tmp_path / "c")]) == 0
    assert "sensor.latency_frames | 2" in capsys.readouterr().out
    rep = json.loads((tmp_path / "c" / "calibration.json").read_text())
    assert rep["latency"]["value"] == 2 and (tmp_path / "c" / "calibrated.yaml").is_file()


@pytest.mark.slow
def test_target_metrics_fit_recovers_a_hidden_latency(tmp_path):
    """Targets made by this simulator with a hidden 2-frame latency: the metrics fit finds 2 and matches them."""
    import yaml

    from magnav_gym.experiments.rollout import trial_seeds

    spec0 = tmp_path / "spec.yaml"
    targets = tmp_path / "targets.yaml"
    targets.write_text(yaml.safe_dump({"tolerance": 0.15, "trial_seed": 3, "settings": {
        "mc": {"config": "tasks/monte_carlo.yaml", "trials": 2, "targets": {"mode1": {}, "mode3": {}}}}}))
    spec0.write_text(f"base: tasks/monte_carlo.yaml\ntargets: {targets}\nfree:\n"
                     "  - {param: sensor.latency_frames, lower: 0, upper: 4}\n"
                     "  - {param: sensor.processing_delay, lower: 0.0, upper: 0.03}\npopsize: 4\nmaxiter: 3\n")
    spec = C.load_spec(spec0)
    (setting,), _, seed = C.load_targets(spec)
    hidden = {"sensor.latency_frames": 2, "sensor.processing_delay": 0.0}
    tg = {}
    for mode in ("mode1", "mode3"):
        m = C.closed_loop_metrics(setting, mode, [hidden], trial_seeds(seed, 2))
        tg[mode] = {k: float(m[k][0]) for k in ("Er", "ErMax", "NMax")}
    targets.write_text(yaml.safe_dump({"tolerance": 0.15, "trial_seed": 3, "settings": {
        "mc": {"config": "tasks/monte_carlo.yaml", "trials": 2, "targets": tg}}}))
    out = C.calibrate(spec0, out=tmp_path / "fit", quiet=True, progress=False)
    rep = json.loads((out / "calibration.json").read_text())
    assert rep["fitted"]["sensor.latency_frames"] == 2
    assert rep["within_tolerance"] == rep["n_cells"] == 6
    prof = rep["latency_profile_chi2"]
    assert min(prof, key=prof.get) == "2" and (out / "calibrated.yaml").is_file()
    with pytest.raises(Exception, match="exactly one"):
        bad = tmp_path / "bad.yaml"
        bad.write_text(spec0.read_text() + "log: x.csv\n")
        C.load_spec(bad)
    boot = tmp_path / "boot.yaml"
    boot.write_text(spec0.read_text() + "bootstrap: 2\n")
    with pytest.raises(Exception, match="a target-metric fit has no log"):
        C.calibrate(boot, out=tmp_path / "boot", quiet=True, progress=False)
    assert not (tmp_path / "boot").exists()  # refused before anything is written


def _toy(a0=2.0, b0=-1.0, sigma=0.05, n=60, seed=0):
    """A tiny least-squares problem: y = a t + b t^2 + noise, and a third coordinate c that the data does not
    see except through a jag (an extra residual that switches between 0 and sqrt(2), chi2 +-2, as c crosses
    steps of 1/37: a regime switch that a Jacobian reads as curvature)."""
    t = np.linspace(0.0, 1.0, n)
    y = a0 * t + b0 * t ** 2 + np.random.default_rng(seed).normal(0.0, sigma, n)

    def rfun(X):
        X = np.atleast_2d(X)
        fit = (X[:, :1] * t + X[:, 1:2] * t ** 2 - y) / sigma
        jag = np.sqrt(2.0) * (np.floor(X[:, 2] * 37.0) % 2.0)
        return np.concatenate([fit, jag[:, None]], axis=1)

    A = np.stack([t, t ** 2], axis=1) / sigma
    ab = np.linalg.lstsq(A, y / sigma, rcond=None)[0]
    std = np.sqrt(np.diag(np.linalg.inv(A.T @ A)))
    return rfun, ab, std


def test_the_profile_verdict_is_not_identifiable_for_a_flat_or_jagged_profile_and_identified_for_a_rising_one():
    rfun, ab, std = _toy()
    lo, hi = np.array([-5.0, -5.0, 0.0]), np.array([5.0, 5.0, 1.0])
    x_fit = np.array([ab[0], ab[1], 0.30])  # c in a jag's low half
    chi_fit = float(np.sum(rfun(x_fit) ** 2))
    verdicts = {}
    for i in range(3):
        pr = C.profile_parameter(rfun, x_fit, chi_fit, lo, hi, i, near_step=0.01 * (hi[i] - lo[i]))
        s = C.profile_summary(pr["values"], pr["chi2"], float(x_fit[i]))
        verdicts[i] = C.profile_verdict(s, float(x_fit[i]))
        if i < 2:  # linear in a and b: the profile (b, resp. a, re-optimised) is the exact parabola, std = OLS std
            assert s["rises_lower"] and s["rises_upper"] and s["std"] == pytest.approx(std[i], rel=0.05), (i, s)
            assert s["interval"][0] < x_fit[i] < s["interval"][1]
        else:  # jags of chi2 +2 never reach +3.84: flat within the bounds, no finite std
            assert not (s["rises_lower"] and s["rises_upper"]) and s["std"] == math.inf and s["max_rise"] < 3.84
    assert verdicts == {0: "yes", 1: "yes", 2: "no"}
    # a profile rising on one side only (the data bounds the value from above) is not identifiable either
    v = np.linspace(0.0, 1.0, 21)
    one_side = C.profile_summary(v, np.where(v > 0.5, 100.0 * (v - 0.5) ** 2, 0.0), 0.2)
    assert one_side["rises_upper"] and not one_side["rises_lower"] and C.profile_verdict(one_side, 0.2) == "no"
    assert one_side["interval"][0] == 0.0 and 0.5 < one_side["interval"][1] < 0.75
    # past 3.84 on both sides but only to a plateau of 10 on one (below the decisive 16): not identifiable
    plateau = C.profile_summary(v, np.minimum(100.0 * (v - 0.5) ** 2, np.where(v > 0.5, 10.0, np.inf)), 0.5)
    assert plateau["rises_lower"] and not plateau["rises_upper"] and C.profile_verdict(plateau, 0.5) == "no"
    # a fit outside its own profile's interval (the profile found a lower chi2 elsewhere) is not identified
    away = C.profile_summary(v, 100.0 * (v - 0.5) ** 2, 0.8)
    assert away["rises_lower"] and away["rises_upper"] and not away["contains_fit"]
    assert C.profile_verdict(away, 0.8) == "no"


def test_the_latency_profile_reoptimises_and_uses_the_same_threshold():
    rfun, ab, _ = _toy()
    lo, hi = np.array([-5.0, -5.0, 0.0]), np.array([5.0, 5.0, 1.0])
    x = np.array([ab[0] + 0.5, ab[1], 0.3])  # far from a's optimum: only re-optimisation finds each latency's chi2

    def at(extra):  # latency L adds extra[L]^2 to every chi2
        return lambda L: lambda X: np.concatenate([rfun(X), np.full((len(np.atleast_2d(X)), 1), extra[L])], axis=1)

    near = at({0: 3.0, 1: 2.5, 2: 0.0, 3: np.sqrt(2.0)})  # L = 3 within 3.84 of L = 2
    prof = C.latency_profile(near, x, range(4), lo, hi, lower_is_physical=True)
    assert prof["best"] == 2 and prof["interval"] == [2, 3] and prof["identified"] == "no"
    direct = [float(np.sum(near(L)(x[None]) ** 2)) for L in range(4)]
    assert all(p < d - 10.0 for p, d in zip(prof["chi2"], direct))  # re-optimised, not read at the start point
    clear = at({0: 5.0, 1: 4.5, 2: 0.0, 3: 4.5})  # every other latency +20 or more
    assert C.latency_profile(clear, x, range(4), lo, hi, lower_is_physical=True)["identified"] == "yes"
    prof2 = C.latency_profile(clear, x, range(3), lo, hi, lower_is_physical=True)
    assert prof2["interval"] == [2, 2] and prof2["identified"] == "no"  # best at the range's upper end
    low = at({0: 0.0, 1: 5.0, 2: 6.0})  # best 0 at a lower bound of 0: nothing below it to rise to
    assert C.latency_profile(low, x, range(3), lo, hi, lower_is_physical=True)["identified"] == "yes"
    assert C.latency_profile(low, x, range(3), lo, hi, lower_is_physical=False)["identified"] == "no"


def test_the_pattern_polish_never_raises_chi2_and_steps_off_a_jag():
    rfun, ab, _ = _toy()
    lo, hi = np.array([-5.0, -5.0, 0.0]), np.array([5.0, 5.0, 1.0])
    x0 = np.array([ab[0] + 0.02, ab[1] - 0.02, 0.05])  # c on a jag's upper half (floor(1.85) = 1)
    f = lambda X: np.sum(rfun(X) ** 2, axis=1)  # noqa: E731
    x, c = C._pattern_polish(f, x0, lo, hi)
    assert c < f(x0[None])[0] - 2.0 and c == pytest.approx(f(x[None])[0])  # off the jag (chi2 -2) and downhill
    assert np.allclose(x[:2], ab, atol=0.02) and np.floor(x[2] * 37.0) % 2.0 == 0.0


@pytest.mark.slow
def test_identified_parameters_of_drawn_hidden_sets_lie_within_their_reported_uncertainty():
    """Issue 25 §2's property on the first 4 of ``recovery_cases`` (mode 1 bench, mode 2 chirp, mode 3 triangle,
    mode 1 point-to-point; starts 30 % away; 150 frames, a small search): every parameter reported identified
    lies within 3 of its reported standard deviations of the truth, and none is reported identified at < 1 %
    with an error > 10 %. The 20-set version (the >= 95 % criterion): benchmarks/bench_calibrate.py --draws 20."""
    cases = C.recovery_cases(4, frames=C.RECOVERY_FRAMES, search=C.RECOVERY_SEARCH)
    assert {c["policy"] for c in cases} == {"mode1", "mode2", "mode3"} and len({c["scenario"] for c in cases}) == 4
    rows = [C._recovery_unit(c) for c in cases]
    v = C.recovery_verdicts(rows)
    assert v["identified"] >= 8, v  # the property is about something: k_r0 and the coupling at least, every fit
    assert v["within_3_std"] == v["identified"] and not v["false_precision"], (v, rows)
    # the Jacobian alone would have claimed more than the data holds somewhere (why the verdict is the profile's)
    assert any(p["identified"] == "no" and p["local_rel_std"] is not None and p["local_rel_std"] < 0.5
               for r in rows for p in r["params"].values())
