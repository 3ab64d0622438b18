"""Issue 22: `magnav reproduce --controllers ours|paper|both`, the paper presets in the benchmark, the load
measures next to NMax, and the gains in evaluate's run record."""

import json

import pytest

from magnav_gym.params import UserInputError

PRESETS = ("mode1-paper", "mode2-paper", "mode3-paper")
ONE_SET_KEYS = {"checks", "table4", "table5", "table2", "table6", "pareto", "config"}


@pytest.mark.slow
def test_reproduce_both_sets_side_by_side_then_resume(tmp_path, monkeypatch, capsys):
    """Both sets on a tiny run: each set's report has the keys of a one-set report, the `ours` set's equals a
    run of `ours` alone (so `both` changes nothing about it), the paper set's data and figures live under
    paper/, the goal is stated per set; --resume reuses everything and refuses another set."""
    from magnav_gym.experiments import reproduce as R

    monkeypatch.setattr(R, "_learned_stage", lambda *a, **k: "")  # the learned stage is the benchmark's test
    both = R.reproduce(str(tmp_path / "both"), quick=True, trials=4, progress=False, controllers="both")
    printed = capsys.readouterr().out
    assert "Goal (issue 22) for `paper`" in printed and "[mode1-paper]" not in printed
    rep = json.loads((both / "report.json").read_text())
    assert rep["controllers"] == "both" and set(rep["controller_sets"]) == {"ours", "paper"}
    for s, modes in R.CONTROLLER_SETS.items():
        one = rep["controller_sets"][s]
        assert set(one) == ONE_SET_KEYS
        assert set(one["table5"]["mean"]) == set(modes) and set(one["table4"]) == set(modes)
        goal = rep["goal"][s]
        claims = [c["claim"] for c in goal["checks"]]
        assert sum(c.startswith("Table 5 Er ") for c in claims) == 3 and sum("Table 4" in c for c in claims) == 9
        assert any(c.startswith("Table 2") for c in claims) and goal["conflict"]
        # each goal entry is what the measured means say, against the paper's printed Table 5
        for c in goal["checks"]:
            if c["claim"].startswith("Table 5 Er "):
                m = c["claim"].split()[3]
                rel = one["table5"]["mean"][m]["Er"] / R.PAPER_TABLE5[R._base(m)]["Er"] - 1
                assert c["holds"] == (abs(rel) <= R.GOAL_TOL)
    for fig in ("fig6_time_series.png", "fig9_pareto.png", "fig10_shear_thinning.png"):
        assert (both / fig).stat().st_size > 1000 and (both / "paper" / fig).stat().st_size > 1000
    assert sorted(p.name for p in (both / "paper" / "mc").glob("*.npz")) == [f"{m}_0000.npz" for m in PRESETS]
    md = (both / "report.md").read_text()
    for part in ("## Goal (issue 22)", "## Controller set `ours`", "## Controller set `paper`", "| mode3-paper |",
                 "NMax_late"):
        assert part in md

    ours = R.reproduce(str(tmp_path / "ours"), quick=True, trials=4, progress=False, quiet=True)
    alone = json.loads((ours / "report.json").read_text())
    assert set(alone) == ONE_SET_KEYS and alone == rep["controller_sets"]["ours"]
    assert not (ours / "paper").exists() and "controllers" not in json.loads((ours / "settings.json").read_text())

    mtimes = {p: p.stat().st_mtime_ns for p in both.rglob("*.npz")}
    with pytest.raises(UserInputError, match="--controllers both, not paper"):
        R.reproduce(str(both), resume=True, controllers="paper", progress=False, quiet=True)
    R.reproduce(str(both), resume=True, progress=False, quiet=True)  # its own set, nothing recomputed
    assert {p: p.stat().st_mtime_ns for p in both.rglob("*.npz")} == mtimes
    assert json.loads((both / "report.json").read_text()) == rep


def test_resume_refuses_another_controller_set(tmp_path):
    """Before any work: the recorded set (an output record, or an old folder's settings.json) is the run's."""
    from magnav_gym.experiments.reproduce import reproduce
    from magnav_gym.fileio import record_output

    run = tmp_path / "paper"
    run.mkdir()
    record_output(run, "reproduce", {"quick": True, "trials": 4, "controllers": "paper"})
    for other in ("ours", "both"):
        with pytest.raises(UserInputError, match=f"--controllers paper, not {other}"):
            reproduce(str(run), resume=True, controllers=other, quiet=True, progress=False)
    ours = tmp_path / "ours"
    ours.mkdir()
    record_output(ours, "reproduce", {"quick": True, "trials": 4})  # a default run records no set
    with pytest.raises(UserInputError, match="--controllers ours, not paper"):
        reproduce(str(ours), resume=True, controllers="paper", quiet=True, progress=False)
    old = tmp_path / "old"
    old.mkdir()
    (old / "settings.json").write_text('{"quick": true, "trials": 4, "controllers": "both"}')
    with pytest.raises(UserInputError, match="--controllers both, not ours"):
        reproduce(str(old), resume=True, controllers="ours", quiet=True, progress=False)
    with pytest.raises(UserInputError, match="choose one of ours, paper, both"):
        reproduce(str(tmp_path / "new"), controllers="papers", quiet=True, progress=False)
    assert not (tmp_path / "new").exists()


def test_benchmark_and_cli_list_the_paper_presets(capsys):
    from magnav_gym.cli import main
    from magnav_gym.controllers import POLICIES
    from magnav_gym.experiments.benchmark import SCRIPTED

    assert set(PRESETS) <= set(SCRIPTED) and {"mode1", "mode2", "mode3"} <= set(SCRIPTED)
    assert set(SCRIPTED) <= set(POLICIES)
    for cmd, flag in (("evaluate", "--policy"), ("compare", "--policies"), ("reproduce", "--controllers")):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert flag in text and ("mode3-paper" in text or "paper" in text)
    with pytest.raises(SystemExit):
        main(["compare", "--help"])
    assert "mode1-paper,mode2-paper,mode3-paper" in capsys.readouterr().out.replace("\n", "").replace(" ", "")


def test_summary_table_reports_load_measures_next_to_nmax():
    from magnav_gym.experiments.benchmark import summary_table

    s = {"Er": [1e-3, 0], "NMax": [0.675e-6, 0], "NMax_late": [0.5e-6, 0], "N_rms": [0.4e-6, 0]}
    report = {"per_task": {"transit": {"split": "test", "summary": {"mode3-paper": s}}}, "goals": []}
    table = summary_table(report)
    assert "mode3-paper Er / NMax / NMax_late / N_rms" in table
    assert "| 1.000 / 0.675 / 0.500 / 0.400 |" in table


@pytest.mark.slow
def test_evaluate_records_the_resolved_gains(tmp_path):
    import yaml

    from magnav_gym.controllers import load_preset
    from magnav_gym.controllers.gains import gains_record
    from magnav_gym.experiments.evaluate import evaluate

    evaluate("mode3-paper", episodes=1, out=str(tmp_path / "e"), progress=False, quiet=True)
    rec = yaml.safe_load((tmp_path / "e" / "run.yaml").read_text())
    assert rec["gains"] == gains_record(load_preset("mode3-paper")) and rec["gains"]["feedforward"] is False


# ------------------------------------------------------------------ controller gains as calibrated parameters
def _spec(tmp_path, free: str, extra: str = "") -> str:
    p = tmp_path / "spec.yaml"
    p.write_text(f"base: tasks/monte_carlo.yaml\ntargets: t.yaml\nfree:\n  - {free}\n{extra}")
    return str(p)


def test_controller_parameters_are_checked_in_the_spec(tmp_path):
    from magnav_gym.config import ConfigError
    from magnav_gym.experiments.calibrate import load_spec

    (tmp_path / "t.yaml").write_text("settings: {}\n")
    spec = load_spec(_spec(tmp_path, "{param: controller.mode3-paper.k_p, lower: 1.0e-5, upper: 5.0e-5}"))
    assert spec.free[0].param == "controller.mode3-paper.k_p"
    spec = load_spec(_spec(tmp_path, "{param: controller.mode3-paper.n_star, lower: 4.0e-7, upper: 2.0e-6}"))
    assert spec.free[0].param == "controller.mode3-paper.n_star"  # each env starts at its own N*'s pose
    for free, match in (("{param: controller.mode9.k_p, lower: 0, upper: 1}", "not a scripted controller"),
                        ("{param: controller.mode3-paper.w_n, lower: 0, upper: 1}", "no fittable gain 'w_n'"),
                        ("{param: controller.mode1-paper.k_d, lower: 0, upper: 1}", "no fittable gain 'k_d'"),
                        ("{param: controller.mode3-paper.k_i, lower: -1.0e-5, upper: 1.0e-5}", "not a valid gain")):
        with pytest.raises(ConfigError, match=match):
            load_spec(_spec(tmp_path, free))
    (tmp_path / "log.csv").write_text("t,x_cam,x_m,theta_m,x_m_cmd,theta_cmd\n")
    p = tmp_path / "logspec.yaml"
    p.write_text("base: tasks/monte_carlo.yaml\nlog: log.csv\nfree:\n"
                 "  - {param: controller.mode3-paper.k_p, lower: 1.0e-5, upper: 5.0e-5}\n")
    with pytest.raises(ConfigError, match="closed loop"):
        load_spec(p)


@pytest.mark.slow
def test_target_fit_recovers_a_hidden_controller_gain(tmp_path):
    """Targets made by mode3-paper with a hidden k_p (a synthetic target set): the fit frees
    controller.mode3-paper.k_p, finds the hidden value, writes it as a gains file the controllers load, and
    scores it on a trial seed the fit never used. The closed-loop metrics are rough in a gain (stick-slip: on 2
    trials a relative change of 3e-6 in k_p moves Er by 2.5 %), so the recovery is to 10 %; the preset's own
    k_p (2.4e-5) would be 27 % off."""
    import yaml

    from magnav_gym.config import make_config
    from magnav_gym.controllers import load_preset, policy_from_file
    from magnav_gym.experiments.benchmark import config_root
    from magnav_gym.experiments.calibrate import Setting, calibrate, closed_loop_metrics
    from magnav_gym.experiments.rollout import trial_seeds

    hidden, key = 3.3e-5, "controller.mode3-paper.k_p"
    mc = Setting("mc", make_config(config_root() / "tasks" / "monte_carlo.yaml"), 4, {})
    sim = closed_loop_metrics(mc, "mode3-paper", [{key: hidden}], trial_seeds(5, 4))
    targets = {"mode3-paper": {"Er": float(sim["Er"][0]), "ErMax": float(sim["ErMax"][0])}}
    (tmp_path / "t.yaml").write_text(yaml.safe_dump({"tolerance": 0.05, "trial_seed": 5, "report_trial_seed": 6,
                                                     "settings": {"mc": {"config": "tasks/monte_carlo.yaml",
                                                                         "trials": 4, "targets": targets}}}))
    spec = _spec(tmp_path, f"{{param: {key}, lower: 1.2e-5, upper: 6.0e-5, log_scale: true}}",
                 "popsize: 6\nmaxiter: 8\nseed: 0\n")
    out = calibrate(spec, tmp_path / "fit", quiet=True, progress=False)
    rep = json.loads((out / "calibration.json").read_text())
    assert rep["fitted"][key] == pytest.approx(hidden, rel=0.1)
    assert rep["report_trial_seed"] == 6 and len(rep["report_cells"]) == 2
    pol = policy_from_file(out / "gains_mode3-paper.yaml")
    preset = load_preset("mode3-paper")
    assert pol.gains.k_p == pytest.approx(rep["fitted"][key]) and pol.gains.n_star == preset.n_star
    assert "controller" not in (out / "calibrated.yaml").read_text().split("\n", 2)[2]
    make_config(out / "calibrated.yaml")  # the plant file stays an env config


def test_another_monte_carlo_seed_is_recorded_resumed_and_checked(tmp_path, monkeypatch):
    """--seed: the Monte Carlo stages draw other trials (the presets on trials their gains never saw); the
    seed is recorded, the folder resumes with it and refuses another; a folder without one is seed 7's."""
    from magnav_gym.experiments import reproduce as R
    from magnav_gym.experiments.rollout import trial_seeds
    from magnav_gym.fileio import record_output

    calls = []

    def fake_mc(run, tag, overrides, n, seed, *a, **k):
        calls.append((tag, seed))
        raise KeyboardInterrupt  # stop before any rollout: only the wiring is tested here

    monkeypatch.setattr(R, "_monte_carlo", fake_mc)
    monkeypatch.setattr(R, "_table4", lambda *a, **k: {"metrics": {}, "traces": {}, "overrides": {}})
    with pytest.raises(KeyboardInterrupt):
        R.reproduce(str(tmp_path / "s8"), quick=True, trials=4, progress=False, quiet=True, seed=8)
    assert calls == [("mc", 8)]
    settings = json.loads((tmp_path / "s8" / "settings.json").read_text())
    assert settings["seed"] == 8
    run_yaml = (tmp_path / "s8" / "run.yaml").read_text()
    assert "monte_carlo_seed: 8" in run_yaml and str(trial_seeds(8, 4)[0]) in run_yaml
    with pytest.raises(UserInputError, match="--seed 8, not 7"):
        R.reproduce(str(tmp_path / "s8"), resume=True, seed=7, progress=False, quiet=True)
    with pytest.raises(KeyboardInterrupt):
        R.reproduce(str(tmp_path / "s8"), resume=True, progress=False, quiet=True)
    assert calls[-1] == ("mc", 8)
    with pytest.raises(UserInputError, match="non-negative integer"):
        R.reproduce(str(tmp_path / "neg"), seed=-1, progress=False, quiet=True)
    assert not (tmp_path / "neg").exists()
    old = tmp_path / "old"
    old.mkdir()
    record_output(old, "reproduce", {"quick": True, "trials": 4})  # a run from before the option: seed 7
    with pytest.raises(UserInputError, match="--seed 7, not 9"):
        R.reproduce(str(old), resume=True, seed=9, progress=False, quiet=True)


def test_candidates_differing_in_n_star_are_independent_in_one_batch():
    """A DE population runs as one batch: each candidate's metrics must be those it gets alone (mode 3's start
    pose follows each env's own N*; before, the batch's smallest N* set every env's)."""
    import numpy as np

    from magnav_gym.config import make_config
    from magnav_gym.experiments.calibrate import Setting, closed_loop_metrics

    cfg = make_config(scenario_name="sim", overrides={"randomization.enabled": False, "scenario.horizon": 2.0})
    setting = Setting("t", cfg, 1, {})
    cands = [{"controller.mode3-paper.n_star": 0.5e-6}, {"controller.mode3-paper.n_star": 1.8e-6}]
    both = closed_loop_metrics(setting, "mode3-paper", cands, [3])
    for k, c in enumerate(cands):
        alone = closed_loop_metrics(setting, "mode3-paper", [c], [3])
        for m in ("Er", "NMax"):
            np.testing.assert_allclose(both[m][k], alone[m][0], rtol=1e-12)
    assert both["NMax"][0] != both["NMax"][1]
