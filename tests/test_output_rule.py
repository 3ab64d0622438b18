"""Issue 26, the core commands: one output rule for every command that writes (a new folder is claimed
atomically and is unique; a non-empty folder is refused unless it is resumable or --overwrite is given;
--resume checks what it resumes), and the misuse cases of the issue, each as a test."""

import json
import re
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from magnav_gym import fileio
from magnav_gym.cli import main
from magnav_gym.config import ConfigError, make_config
from magnav_gym.experiments import benchmark as B
from magnav_gym.experiments import calibrate as C
from magnav_gym.fileio import MARKER, OutputError, output_dir, read_output_record


def _cli(capsys, argv):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.err.strip().splitlines(), cap.out


def _flags_of(cmd: str, capsys) -> set[str]:
    with pytest.raises(SystemExit):
        main([cmd, "--help"])
    return set(re.findall(r"--[a-z][a-z-]*", capsys.readouterr().out))


@pytest.fixture
def no_shipped(monkeypatch):
    """No shipped learned recipes (loading them is the benchmark's own test): scripted controllers only."""
    monkeypatch.setattr(B, "shipped_recipes", lambda *a, **k: {})


@pytest.fixture
def one_stamp(monkeypatch):
    """Every default folder name from the same second, as for runs started together."""
    monkeypatch.setattr(fileio, "_stamp", lambda: "20260101-000000")


def _tiny_calibration(tmp_path: Path, frames: int = 40) -> Path:
    """The shipped example log's first ``frames`` frames and one free parameter (a fit of a second or so)."""
    import dataclasses

    full = C.read_log(C.example_spec().parent / "example_log.csv")
    short = C.RunLog(*(a[:frames] for a in dataclasses.astuple(full)[:5]), full.x_ref[:frames])
    log = C.write_log(tmp_path / "short.csv", short)
    base = (C.example_spec().parent.parent / "tasks" / "bench.yaml").resolve()
    spec = tmp_path / "spec.yaml"
    spec.write_text(f"base: {base}\nlog: {log}\nfree:\n  - {{param: drive.coupling, lower: 0.5, upper: 1.5}}\n"
                    "noise: {x_cam: 5.0e-5, x_m: 1.0e-5, theta_m: 1.0e-3}\npopsize: 4\nmaxiter: 1\n"
                    "polish_starts: 1\n")
    return spec


# ------------------------------------------------------------------------------------------ the helper
def test_default_folders_are_claimed_at_once_and_unique_within_one_second(tmp_path, one_stamp):
    with fileio.discard_unused_outputs():
        a = output_dir(None, "eval", root=str(tmp_path), command="evaluate", settings={"seed": 1})
        b = output_dir(None, "eval", root=str(tmp_path), command="evaluate", settings={"seed": 2})
    assert a != b and a.name == "eval-20260101-000000" and b.name == "eval-20260101-000000-2"
    rec = read_output_record(b)
    assert rec["command"] == "evaluate" and rec["settings"] == {"seed": 2} and rec["code"]


def test_a_command_that_fails_before_writing_leaves_nothing_behind(tmp_path):
    with pytest.raises(RuntimeError), fileio.discard_unused_outputs():
        output_dir(tmp_path / "new" / "deeper", "x", command="x")
        raise RuntimeError("failed before its first result")
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "kept").mkdir()  # an empty folder the user made is claimed, and given back as it was
    with pytest.raises(RuntimeError), fileio.discard_unused_outputs():
        output_dir(tmp_path / "kept", "x", command="x")
        raise RuntimeError
    assert (tmp_path / "kept").is_dir() and list((tmp_path / "kept").iterdir()) == []


def test_resume_names_the_difference(tmp_path):
    with fileio.discard_unused_outputs():
        d = output_dir(tmp_path / "r", "reproduce", command="reproduce", settings={"quick": True, "trials": 4})
    (d / "report.md").write_text("finished")
    with pytest.raises(OutputError, match=r"`magnav reproduce`, not `magnav benchmark`"):
        output_dir(d, "benchmark", command="benchmark", resume=True)
    with pytest.raises(OutputError, match=r"trials = 4 there, 8 now"):
        output_dir(d, "reproduce", command="reproduce", settings={"quick": True, "trials": 8}, resume=True)
    rec = json.loads((d / MARKER).read_text())
    (d / MARKER).write_text(json.dumps(dict(rec, code="0.0.1+000000000000")))
    with pytest.raises(OutputError, match=r"made by code 0.0.1\+000000000000"):
        output_dir(d, "reproduce", command="reproduce", settings={"quick": True, "trials": 4}, resume=True)
    assert (d / "report.md").read_text() == "finished"


# ---------------------------------------------------------------------- the rule, once per command
ARGV = {  # the smallest run of each command; {out} is the output folder
    "run": ["run", "--seconds", "0.3"],
    "evaluate": ["evaluate", "--policy", "mode1", "--episodes", "2"],
    "compare": ["compare", "--policies", "mode1", "--trials", "2"],
    "benchmark": ["benchmark", "--tasks", "transit", "--trials", "2", "--no-sweep"],
    "constrained": ["constrained", "--trials", "2", "--quick"],
    "reproduce": ["reproduce", "--quick", "--trials", "2"],
    "calibrate": ["calibrate", "{spec}"],
}
WRITES = {"run": "metrics.json", "evaluate": "summary.json", "compare": "report.json", "benchmark": "report.json",
          "constrained": "report.json", "calibrate": "calibration.json"}


def _argv(cmd, tmp_path, *extra):
    spec = _tiny_calibration(tmp_path) if cmd == "calibrate" else None
    return [a.format(spec=spec) for a in ARGV[cmd]] + list(extra)


@pytest.mark.parametrize("cmd", sorted(ARGV))
def test_every_command_refuses_a_non_empty_folder_and_advises_only_its_own_flags(cmd, tmp_path, capsys,
                                                                                  no_shipped):
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "measured.csv").write_text("precious")
    rc, err, _ = _cli(capsys, _argv(cmd, tmp_path, "--out", str(out)))
    assert rc == 2 and len(err) == 1 and "exists and is not empty" in err[0], err
    advised = set(re.findall(r"--[a-z][a-z-]*", err[0]))
    assert advised and advised <= _flags_of(cmd, capsys), (advised, err[0])
    assert sorted(p.name for p in out.iterdir()) == ["measured.csv"] and (out / "measured.csv").read_text() == "precious"


def _overwrite_and_unique(cmd, tmp_path, capsys, monkeypatch):
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "notes.txt").write_text("kept")
    argv = _argv(cmd, tmp_path)
    rc, err, _ = _cli(capsys, argv + ["--out", str(out), "--overwrite"])
    assert rc == 0, err
    assert (out / "notes.txt").read_text() == "kept" and (out / WRITES[cmd]).is_file()  # nothing else touched
    assert read_output_record(out)["command"] == cmd
    monkeypatch.chdir(tmp_path)
    for _ in range(2):  # two runs in the same second with the default --out: two folders
        assert _cli(capsys, argv)[0] == 0
    made = sorted(p for p in (tmp_path / ("runs" if cmd == "run" else "results")).iterdir())
    assert len(made) == 2 and all((p / WRITES[cmd]).is_file() for p in made), made


@pytest.mark.slow
@pytest.mark.parametrize("cmd", ["run", "evaluate", "compare", "benchmark", "constrained", "calibrate"])
def test_overwrite_and_default_folders_of_every_command(cmd, tmp_path, capsys, monkeypatch, one_stamp,
                                                             no_shipped):
    from magnav_gym.experiments import constrained as CS

    real = CS.tune_mode3  # its budget tuning on 2 trials (the output rule is the point here, not the tuning)
    monkeypatch.setattr(CS, "tune_mode3", lambda task, trials, be, quick: real(task, 2, be, quick))
    _overwrite_and_unique(cmd, tmp_path, capsys, monkeypatch)


def test_reproduce_offers_resume_not_overwrite(tmp_path, capsys):
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "x").write_text("x")
    rc, err, _ = _cli(capsys, ["reproduce", "--quick", "--out", str(tmp_path / "r")])
    assert rc == 2 and "--resume" in err[0] and "--overwrite" not in err[0]


# ---------------------------------------------------------------------------------- the reproductions
def test_r2_calibrate_example_does_not_overwrite_a_measured_log(tmp_path, capsys):
    rig = tmp_path / "rig.csv"
    rig.write_text("t,x_cam\n0,1\n")
    rc, err, _ = _cli(capsys, ["calibrate", "--example", str(rig)])
    assert rc == 2 and len(err) == 1 and "exists" in err[0] and "--overwrite" in err[0]
    assert rig.read_text() == "t,x_cam\n0,1\n" and not (tmp_path / "rig.hidden.yaml").exists()
    hidden = tmp_path / "new.hidden.yaml"  # the file written beside it is protected too
    hidden.write_text("mine")
    assert main(["calibrate", "--example", str(tmp_path / "new.csv")]) == 2 and hidden.read_text() == "mine"
    assert not (tmp_path / "new.csv").exists()


def test_r2_calibrate_example_overwrites_when_asked(tmp_path, capsys):
    rig = tmp_path / "rig.csv"
    rig.write_text("old")
    assert main(["calibrate", "--example", str(rig), "--overwrite"]) == 0
    assert C.read_log(rig).frames > 100


def _a_finished_reproduce_folder(d: Path, legacy: bool) -> dict[str, str]:
    d.mkdir()
    if legacy:  # made before the output record: its settings.json says what it is
        (d / "settings.json").write_text('{"quick": true, "trials": 4}')
    else:
        fileio.record_output(d, "reproduce", {"quick": True, "trials": 4})
    files = {"report.md": "# magnav reproduce", "report.json": "{}", "run.yaml": "seeds: 7\n"}
    for k, v in files.items():
        (d / k).write_text(v)
    return files


@pytest.mark.parametrize("legacy", [False, True])
def test_r3_benchmark_resume_refuses_a_reproduce_folder(tmp_path, capsys, no_shipped, legacy):
    d = tmp_path / "rep"
    files = _a_finished_reproduce_folder(d, legacy)
    rc, err, _ = _cli(capsys, ["benchmark", "--tasks", "transit", "--trials", "2", "--no-sweep", "--out", str(d),
                               "--resume"])
    assert rc == 2 and len(err) == 1, err
    assert ("magnav reproduce" if not legacy else MARKER) in err[0], err[0]
    assert {k: (d / k).read_text() for k in files} == files


@pytest.mark.slow
def test_r3_resume_refuses_other_settings_and_reuses_finished_cells(tmp_path, capsys, no_shipped, monkeypatch):
    from magnav_gym.experiments import units

    d = tmp_path / "b"
    argv = ["benchmark", "--tasks", "transit", "--trials", "2", "--no-sweep", "--out", str(d)]
    assert main(argv) == 0
    capsys.readouterr()
    rc, err, _ = _cli(capsys, argv[:4] + ["3"] + argv[5:] + ["--resume"])
    assert rc == 2 and "trials = 2 there, 3 now" in err[0], err
    calls = []
    real = units.rollout_unit
    monkeypatch.setattr(units, "rollout_unit", lambda u: calls.append(u) or real(u))
    assert main(argv + ["--resume"]) == 0 and calls == []  # every cell reused


@pytest.mark.slow
def test_r5_concurrent_default_runs_keep_every_result(tmp_path):
    procs = [subprocess.Popen([sys.executable, "-m", "magnav_gym.cli", "evaluate", "--policy", "mode1",
                               "--episodes", "3", "--seed", str(s)], cwd=tmp_path, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for s in (1, 2, 3)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1][-500:] for o in outs]
    folders = sorted((tmp_path / "results").iterdir())
    assert len(folders) == 3
    seeds = sorted(json.loads((f / "summary.json").read_text())["seed"] for f in folders)
    assert seeds == [1, 2, 3]
    wrote = sorted(re.search(r"wrote (\S+)/trials.csv", o[0]).group(1) for o in outs)
    assert len(set(wrote)) == 3


def test_r9_bootstrap_needs_two_replicates(tmp_path, capsys):
    spec = _tiny_calibration(tmp_path)
    rc, err, _ = _cli(capsys, ["calibrate", str(spec), "--bootstrap", "1", "--out", str(tmp_path / "c")])
    assert rc == 2 and len(err) == 1 and "at least 2 replicates" in err[0] and "spread" in err[0]
    assert not (tmp_path / "c").exists()


def test_r9_a_log_too_short_to_identify_anything_is_refused(tmp_path, capsys):
    spec = _tiny_calibration(tmp_path, frames=2)
    rc, err, _ = _cli(capsys, ["calibrate", str(spec), "--out", str(tmp_path / "c")])
    assert rc == 2 and len(err) == 1 and "2 frames cannot identify 2 parameters" in err[0], err
    assert not (tmp_path / "c").exists()


@pytest.mark.slow
def test_r10_reproduce_resume_keeps_the_learned_stage_finished_cells(tmp_path, monkeypatch):
    """The learned stage (a benchmark inside the reproduce folder) interrupted after two of its units: the
    resume computes only the others (it used to delete the stage and run all of them again)."""
    from magnav_gym.experiments import reproduce as R
    from magnav_gym.experiments import units
    from magnav_gym.experiments.results import ResultsDir

    pytest.importorskip("stable_baselines3")
    real_benchmark = B.benchmark
    monkeypatch.setattr(B, "shipped_recipes", lambda *a, **k: {"stand-in": tmp_path})
    monkeypatch.setattr(B, "benchmark", lambda learned=None, **kw: real_benchmark(
        {}, **dict(kw, tasks=["transit"], trials=2)))  # scripted controllers and one task: the same code path
    real, calls = units.rollout_unit, []

    def counted(u):
        calls.append(u)
        if stop and len(calls) > stop:
            raise KeyboardInterrupt("stopped (test)")
        return real(u)

    monkeypatch.setattr(units, "rollout_unit", counted)
    run = ResultsDir(tmp_path / "rep")
    stop = 2
    with pytest.raises(KeyboardInterrupt):
        R._learned_stage(run, True, False, 2)
    kept = sorted(p.name for p in (run.path / "benchmark" / "data" / "transit").glob("*.npz"))
    assert len(kept) == 2
    mtimes = {k: (run.path / "benchmark" / "data" / "transit" / k).stat().st_mtime_ns for k in kept}
    calls.clear()
    stop = 0
    table = R._learned_stage(run, True, False, 2)
    total = len(B.SCRIPTED) + 1 + len(B.sweep_units(B.load_suite().task("transit"), [0] * 5, True))  # + random
    assert len(calls) == total - 2 and "transit" in table
    assert {k: (run.path / "benchmark" / "data" / "transit" / k).stat().st_mtime_ns for k in kept} == mtimes


# ------------------------------------------------------------------------------------ the "also" list
@pytest.mark.parametrize("argv", [
    ["run"], ["evaluate", "--policy", "mode1", "--episodes", "2"], ["constrained", "--trials", "2"],
    ["compare", "--policies", "mode1", "--trials", "2"], ["benchmark", "--trials", "2", "--tasks", "transit"],
    ["train", "--algo", "ppo", "--timesteps", "100"],
])
def test_a_negative_seed_is_one_line(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, err, _ = _cli(capsys, argv + ["--seed", "-1"])
    assert rc == 2 and err == ["magnav: error: --seed -1: a non-negative integer"], err
    assert list(tmp_path.iterdir()) == []


def test_a_negative_seed_is_refused_by_the_python_api_too():
    from magnav_gym.experiments.constrained import constrained
    from magnav_gym.experiments.evaluate import evaluate
    from magnav_gym.params import UserInputError

    with pytest.raises(UserInputError, match="seed = -1"):
        evaluate("mode1", episodes=2, seed=-1, quiet=True, progress=False)
    with pytest.raises(UserInputError, match="seed = -1"):
        constrained({}, trials=2, seed=-1, quiet=True, progress=False)


@pytest.mark.parametrize("key, value, match", [
    ("termination.initial_theta", float("nan"), "termination.initial_theta = nan"),
    ("termination.initial_theta", float("inf"), "termination.initial_theta = inf: must be finite"),
    ("reward.normal_weight", 1e308, "reward.normal_weight = 1e+308: beyond any sensible value"),
    ("reward.normal_weight", "1e308", "reward.normal_weight = 1e+308"),
    ("plant.mo.mass", -float("inf"), "plant.mo.mass = -inf"),
])
def test_non_finite_and_absurd_numbers_are_refused_at_load(key, value, match):
    with pytest.raises(ConfigError, match=re.escape(match)):
        make_config(overrides={key: value})


def test_inf_stays_allowed_where_it_means_none():
    cfg = make_config(overrides={"plant.drive.setpoint_bandwidth": float("inf")})
    assert cfg.plant.drive.setpoint_bandwidth == float("inf")


@pytest.mark.parametrize("text", ["termination:\n  initial_theta: .nan\n", "termination:\n  initial_theta: .inf\n",
                                  "reward:\n  normal_weight: 1e308\n"])
def test_a_config_file_with_such_a_number_is_one_line(text, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.yaml").write_text(text)
    rc, err, _ = _cli(capsys, ["evaluate", "--policy", "mode3", "--episodes", "2", "--config", "bad.yaml"])
    assert rc == 2 and len(err) == 1 and text.split(":")[0] in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]


def test_an_address_where_nothing_listens_fails_at_once_with_the_fix(tmp_path, capsys, monkeypatch):
    ray = pytest.importorskip("ray")
    monkeypatch.chdir(tmp_path)
    with socket.socket() as s:  # a local port that was free a moment ago: closed
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]

    def no_init(*a, **k):
        raise AssertionError("ray.init must not be reached (it retries for minutes)")

    monkeypatch.setattr(ray, "init", no_init)
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        rc, err, _ = _cli(capsys, ["evaluate", "--policy", "mode1", "--episodes", "2", "--backend", "ray",
                                   "--address", address])
        assert rc == 2 and len(err) == 1 and address in err[0] and "ray start --head" in err[0], err
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_says_interrupted(capsys, monkeypatch):
    import magnav_gym.cli as cli

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_dispatch", interrupted)
    assert main(["run"]) == 130 and capsys.readouterr().err.strip() == "magnav: interrupted"


def test_validation_errors_are_one_line_and_bugs_keep_their_traceback(capsys, monkeypatch):
    import magnav_gym.cli as cli
    from magnav_gym.experiments.evaluate import _rollout_on
    from magnav_gym.params import UserInputError

    with pytest.raises(UserInputError, match="local backend only"):  # was a bare ValueError: a traceback
        _rollout_on(None, "x/model.zip", make_config(), [1], allow_pickle=True)
    for exc in (ConfigError("reward.normal_weight = nan: not a number"), OutputError("--out x: cannot write there")):
        monkeypatch.setattr(cli, "_dispatch", lambda args, exc=exc: (_ for _ in ()).throw(exc))
        rc, err, _ = _cli(capsys, ["run"])
        assert rc == 2 and err == [f"magnav: error: {exc}"]

    def bug(args):
        raise ZeroDivisionError("a genuine bug")

    monkeypatch.setattr(cli, "_dispatch", bug)
    with pytest.raises(ZeroDivisionError):
        main(["run"])


def test_the_pickle_advice_names_a_command_that_has_the_flag():
    from magnav_gym.cli import _advice

    class UnsafeFileError(ValueError):
        pass

    msg = "model.zip holds pickled objects; load it with allow_pickle=True (--allow-pickle) if you trust the file"
    assert "`magnav evaluate --allow-pickle`" in _advice("benchmark", UnsafeFileError(msg))
    assert _advice("evaluate", UnsafeFileError(msg)) == msg
    assert "--allow-pickle" in _advice("evaluate", UnsafeFileError("pickled"))


def test_a_resumed_folder_is_never_cleaned_up(tmp_path):
    d = tmp_path / "r"
    with fileio.discard_unused_outputs():
        output_dir(d, "benchmark", command="benchmark", settings={})
    with pytest.raises(RuntimeError), fileio.discard_unused_outputs():
        output_dir(d, "benchmark", command="benchmark", settings={}, resume=True)
        raise RuntimeError
    assert (d / MARKER).is_file()
    np.testing.assert_equal(read_output_record(d)["settings"], {})


@pytest.mark.slow
def test_r10_the_table4_stage_keeps_its_finished_runs(tmp_path, monkeypatch):
    from magnav_gym.experiments import reproduce as R
    from magnav_gym.experiments import units
    from magnav_gym.experiments.results import ResultsDir

    real, calls = units.rollout_unit, []

    def counted(u):
        calls.append(u["mode"])
        if len(calls) > 1 and stop:
            raise KeyboardInterrupt("stopped (test)")
        return real(u)

    monkeypatch.setattr(units, "rollout_unit", counted)
    run = ResultsDir(tmp_path / "rep")
    stop = True
    with pytest.raises(KeyboardInterrupt):
        R._table4(run, False, None)
    assert [p.name for p in (run.path / "table4").glob("*.npz")] == ["mode1.npz"]
    calls.clear()
    stop = False
    t4 = R._table4(run, False, None)
    assert calls == ["mode2", "mode3"] and set(t4["metrics"]) == set(R.MODES)
    calls.clear()
    again = R._table4(ResultsDir(tmp_path / "fresh"), False, None)
    assert again["metrics"] == t4["metrics"]  # the kept run is the run
    np.testing.assert_array_equal(again["traces"]["mode1"]["x"], t4["traces"]["mode1"]["x"])


@pytest.mark.parametrize("argv, match", [
    (["compare", "--policies", ",", "--trials", "2"], "name a controller to compare with mode 3"),  # was a traceback
    (["compare", "--policies", "mode3", "--trials", "2"], "name a controller to compare with mode 3"),
    (["evaluate", "--policy", "mode1", "--episodes", "2", "--backend", "ray", "--address", "head-node"],
     "--address 'head-node': use auto"),
])
def test_more_misuse_is_one_line_and_writes_nothing(argv, match, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, err, _ = _cli(capsys, argv)
    assert rc == 2 and len(err) == 1 and match in err[0], err
    assert list(tmp_path.iterdir()) == []
