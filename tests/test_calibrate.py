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
