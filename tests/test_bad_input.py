"""Bad input, by class: each gets a one-line error that names the parameter (with its unit and range where it
has them) and the fix, and nothing is written. Through the command line (exit code 2, one stderr line) and
through the API."""

from __future__ import annotations

import math

import numpy as np
import pytest

from magnav_gym.cli import main
from magnav_gym.config import ConfigError, make_config
from magnav_gym.envs.magnav_env import MagNavEnv
from magnav_gym.envs.vector_env import MagNavVectorEnv
from magnav_gym.params import UserInputError

BAD_YAML = {
    "plant_not_mapping": ("plant: 5\n", "plant: expected a mapping"),
    "typo": ("scenario:\n  horizn: 3.0\n", "Did you mean 'horizon'"),
    "camera_rate": ("plant:\n  sensor:\n    camera_rate: 1.0e-6\n", "camera_rate = 1e-06 Hz: must be in [1, 1000]"),
    "substep": ("plant:\n  numerics:\n    max_substep: 1.0e-9\n", "max_substep = 1e-09 s: must be in"),
    "table_step": ("plant:\n  numerics:\n    table_dx_step: 1.0e-9\n", "table_dx_step"),
    "nan_amplitude": ("scenario:\n  amplitude: .nan\n", "amplitude"),
    "inf_horizon": ("scenario:\n  horizon: .inf\n", "horizon"),
    "latency": ("plant:\n  sensor:\n    latency_frames: 1000\n", "latency_frames = 1000 frames: must be an integer in 0..300"),
    "perturbation_support": ("randomization:\n  perturbations:\n    - {param: contact.dynamic_friction, sigma: 0.5}\n",
                             "can draw 0.6, which is not a valid plant"),
    "unknown_param": ("randomization:\n  perturbations:\n    - {param: contact.friction}\n", "does not exist"),
    "family": ("scenario:\n  kind: family\n  families: [zigzag]\n", "unknown family 'zigzag'"),
    "millimetres": ("scenario:\n  amplitude: 18\n", "did you pass millimetres"),
}


def _cli(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


@pytest.mark.parametrize("case", sorted(BAD_YAML))
def test_bad_config_files_give_one_line_errors_and_write_nothing(case, tmp_path, capsys, monkeypatch):
    text, match = BAD_YAML[case]
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    monkeypatch.chdir(tmp_path)
    rc, err = _cli(capsys, ["evaluate", "--policy", "mode3", "--episodes", "2", "--config", str(cfg)])
    assert rc == 2 and len(err) == 1 and err[0].startswith("magnav: error:"), err
    assert match in err[0], err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]  # no results folder


@pytest.mark.parametrize("argv, match", [
    (["run", "--seconds", "1e9"], "--seconds 1000000000.0: a duration in (0, 3600] s"),
    (["evaluate", "--policy", "mode3", "--episodes", "100000000"], "--episodes 100000000: an integer in 1..100000"),
    (["evaluate", "--policy", "nosuch"], "unknown policy 'nosuch'"),
    (["evaluate", "--policy", "mode3", "--config", "missing.yaml"], "not found"),
    (["train", "--algo", "ppo", "--checkpoint-every", "0", "--timesteps", "100"], "--checkpoint-every = 0"),
    (["train", "--algo", "ppo", "--n-envs", "0", "--timesteps", "100"], "--n-envs = 0: an integer in 1..4096"),
    (["train", "--algo", "ppo", "--seeds", "3-1"], "--seeds '3-1'"),
    (["train", "--algo", "ppo", "--config", "nosuch.yaml"], "not found"),
    (["benchmark", "--trials", "1"], "--trials 1: need 2..100000"),
    (["benchmark", "--tasks", "nosuch", "--trials", "2"], "unknown task 'nosuch'"),
    (["benchmark", "--learned", "ppo"], "--learned 'ppo': use NAME=PATH"),
    (["reproduce", "--trials", "1"], "--trials 1: need 2..100000"),
    (["compare", "--policies", "mode1,nosuch", "--trials", "2"], "unknown policy 'nosuch'"),
])
def test_bad_arguments_give_one_line_errors_and_write_nothing(argv, match, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, err = _cli(capsys, argv)
    assert rc == 2 and len(err) == 1 and err[0].startswith("magnav: error:"), err
    assert match in err[0], err[0]
    assert list(tmp_path.iterdir()) == []


def test_out_folders_are_never_overwritten_or_misused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a-file").write_text("x")
    rc, err = _cli(capsys, ["evaluate", "--policy", "mode1", "--episodes", "2", "--out", "a-file"])
    assert rc == 2 and "a file of that name is in the way" in err[0]
    (tmp_path / "done").mkdir()
    (tmp_path / "done" / "run.yaml").write_text("keep: me\n")
    rc, err = _cli(capsys, ["evaluate", "--policy", "mode1", "--episodes", "2", "--out", "done"])
    assert rc == 2 and "--overwrite" in err[0]
    assert (tmp_path / "done" / "run.yaml").read_text() == "keep: me\n"


@pytest.mark.parametrize("options, match", [
    ({"x0": math.nan}, "reset option 'x0' = nan m: must be a finite number in"),
    ({"theta0": 10.0}, "reset option 'theta0' = 10.0 rad"),
    ({"x_m0": math.inf}, "reset option 'x_m0'"),
    ({"perturbation": {"fluid.drag_coefficient": math.nan}}, "finite numbers"),
    ({"perturbation": {"contact.dynamic_friction": 0.9}}, "exceeds static_friction"),
    ({"reference": [0.0, math.nan] + [0.0] * 11}, "non-finite"),
    ({"reference": [0.0] * 7}, "reference row has"),
    ({"speed": 1}, "unknown reset option"),
])
def test_bad_reset_options_are_refused_and_leave_the_env_needing_a_reset(options, match):
    env = MagNavEnv()
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    with pytest.raises(UserInputError, match=match):
        env.reset(options=options)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))  # the old episode does not step on
    env.reset(seed=1)
    env.step(np.zeros(2, np.float32))


def test_bad_actions_are_refused_by_shape_and_value():
    venv = MagNavVectorEnv(4)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((4, 2)))  # before any reset
    venv.reset(seed=0)
    with pytest.raises(UserInputError, match=r"shape \(2, 4\), expected \(4, 2\)"):
        venv.step(np.zeros((2, 4)))
    a = np.zeros((4, 2))
    a[2, 1] = np.nan
    with pytest.raises(UserInputError, match=r"non-finite value nan at index \(2, 1\)"):
        venv.step(a)
    env = MagNavEnv()
    env.reset(seed=0)
    with pytest.raises(UserInputError, match="expected"):
        env.step(np.zeros(3))


def test_configs_and_overrides_from_python_are_checked_the_same_way():
    with pytest.raises(ConfigError, match="Did you mean 'normal_weight'"):
        make_config(overrides={"reward.normal_weigth": 1.0})
    with pytest.raises(ConfigError, match="lost_weight = -1"):
        make_config(overrides={"reward.lost_weight": -1.0})
    with pytest.raises(UserInputError, match="num_envs = 0"):
        MagNavVectorEnv(0)


# ------------------------------------------------------------------ issue 25 §5: bad input that ended in a traceback
def _one_line(capsys, argv, match):
    """``magnav argv``: exit 2 and one stderr line (no traceback) that contains ``match``."""
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("magnav: error:"), err
    assert match in err[0], err[0]
    return err[0]


def _calibration_spec(tmp_path, log, old=None, new=None):
    from magnav_gym.experiments.calibrate import example_spec

    text = example_spec().read_text().replace("base: tasks/bench.yaml", "base: bench")
    text = text.replace("log: example_log.csv", f"log: {log}")
    if old is not None:
        assert old in text
        text = text.replace(old, new)
    spec = tmp_path / "spec.yaml"
    spec.write_text(text)
    return spec


@pytest.mark.parametrize("kind, match", [
    ("binary", "not UTF-8 text (byte 0)"),  # was UnicodeDecodeError
    ("utf16", "not UTF-8 text (a UTF-16 file)"),  # was UnicodeDecodeError
    ("nul", "holds NUL bytes"),
])
def test_calibrate_refuses_a_log_that_is_not_utf8_text(kind, match, tmp_path, capsys, monkeypatch):
    from magnav_gym.experiments.calibrate import example_spec

    monkeypatch.chdir(tmp_path)
    csv = (example_spec().parent / "example_log.csv").read_text()
    log = tmp_path / "log.csv"
    if kind == "binary":
        log.write_bytes(bytes([0xFA, 0x00, 0xC3, 0x28]) * 300)
    elif kind == "utf16":
        log.write_text(csv, encoding="utf-16")
    else:
        log.write_bytes(b"\x00" * 1000)
    spec = _calibration_spec(tmp_path, log)
    _one_line(capsys, ["calibrate", str(spec), "--out", "cal"], match)
    assert not (tmp_path / "cal").exists()


def test_calibrate_refuses_a_log_larger_than_its_bound(tmp_path, monkeypatch):
    import magnav_gym.experiments.calibrate as C

    log = tmp_path / "log.csv"
    log.write_text((C.example_spec().parent / "example_log.csv").read_text())
    C.read_log(log)  # the shipped example is within the bound
    monkeypatch.setattr(C, "MAX_LOG_BYTES", 1000)
    with pytest.raises(UserInputError, match=r"bytes, more than the 1000 a log may have"):
        C.read_log(log)


@pytest.mark.parametrize("old, new, match", [
    ("x_cam: 5.0e-5", "x_cam: .inf", "noise: finite positive levels"),  # was scipy's "bounds should be finite"
    ("x_cam: 5.0e-5", "x_cam: true", "noise: finite positive levels"),
    ("noise: {x_cam: 5.0e-5, x_m: 1.0e-5, theta_m: 1.0e-3}", "noise: 5", "noise = 5: a mapping"),
    ("lower: 0.05", "lower: abc", "free[0].lower = 'abc': a number"),  # was ValueError from float()
    ("lower: 0.05", "lower: [1]", "free[0].lower = [1]: a number"),
])
def test_calibrate_refuses_a_spec_with_unusable_numbers(old, new, match, tmp_path, capsys, monkeypatch):
    from magnav_gym.experiments.calibrate import example_spec

    monkeypatch.chdir(tmp_path)
    spec = _calibration_spec(tmp_path, example_spec().parent / "example_log.csv", old, new)
    _one_line(capsys, ["calibrate", str(spec), "--out", "cal"], match)
    assert not (tmp_path / "cal").exists()


@pytest.mark.parametrize("section, key, value, match", [
    # magnetization, radius and couple_c ended in ZeroDivisionError inside the step kernel at these values (V M^2
    # underflowed to 0; log(1 - c) = 0); the others are refused by the same physical bounds
    ("magnet", "magnetization", "1.0e-80", "magnetization = 1e-80 A/m: must be >= 1000 A/m"),
    ("mo", "radius", "1.0e-60", "radius = 1e-60 m: must be >= 1e-06 m"),
    ("drive", "couple_c", "1.0e-20", "couple_c = 1e-20: must be >= 1e-06"),
    ("mo", "mass", "1.0e-30", "mass = 1e-30 kg: must be >= 1e-20 kg"),
    ("mo", "susceptibility", "1.0e-9", "susceptibility = 1e-09: must be >= 1e-06"),
    ("fluid", "permittivity", "7.0e-10", "give it relative to eps0, not in F/m"),
    ("contact", "stribeck_speed", "1.0e-9", "stribeck_speed = 1e-09 m/s: must be >= 1e-06 m/s"),
    ("drive", "gear_ratio_theta", "1.0e-3", "gear_ratio_theta = 0.001: must be >= 0.01"),
    ("magnet", "side_x", "1.0e-9", "side_x = 1e-09 m: must be >= 0.0001 m"),  # silently a plant with no force
])
def test_non_physical_plant_parameters_are_refused_with_the_fix(section, key, value, match, tmp_path, capsys,
                                                                 monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "p.yaml").write_text(f"plant:\n  {section}:\n    {key}: {value}\n")
    _one_line(capsys, ["run", "--config", "p.yaml", "--seconds", "1", "--out", "r"], match)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.yaml"]


def test_the_physical_bounds_admit_both_profiles_and_every_shipped_config():
    from magnav_gym.config import config_root
    from magnav_gym.params import profile

    profile("P"), profile("R")
    root = config_root()
    built = 0
    for sub in ("env", "tasks"):
        for f in sorted((root / sub).glob("*.yaml")):
            make_config(f)
            built += 1
    assert built >= 10


@pytest.mark.parametrize("text, match", [
    ("tasks: 5\n", "tasks = 5: a mapping of task name"),  # was AttributeError: 'int' object has no attribute 'items'
    ("tasks: [a, b]\n", "tasks = ['a', 'b']: a mapping of task name"),
    ("tasks:\n  a: 5\n", "tasks.a: expected a mapping"),
    ("tasks:\n  1: {config: tasks/bench.yaml}\n", "task name 1: a non-empty string"),
])
def test_a_benchmark_suite_of_the_wrong_shape_is_refused(text, match, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "suite.yaml").write_text(text)
    _one_line(capsys, ["benchmark", "--suite", "suite.yaml", "--trials", "2", "--no-sweep", "--out", "b"], match)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["suite.yaml"]


@pytest.mark.parametrize("name, text, match", [
    ("binary.yaml", bytes(range(256)), "not UTF-8 text (byte 128)"),  # was UnicodeDecodeError
    ("utf16.yaml", "scenario:\n  horizon: 3.0\n".encode("utf-16"), "not UTF-8 text (a UTF-16 file)"),
    ("laughs.yaml", ("a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]\n" for i in range(1, 9))
        + "scenario:\n  families: *a8\n").encode(), "aliases expand to more than 1000000 values"),
    ("recursive.yaml", b"scenario: &s\n  families: [*s]\n", "a recursive alias"),
    ("deep.yaml", b"scenario: " + b"[" * 600 + b"]" * 600 + b"\n", "nested too deeply"),
])
def test_a_config_file_that_is_not_a_small_utf8_yaml_text_is_refused(name, text, match, tmp_path, capsys,
                                                                     monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / name).write_bytes(text)
    _one_line(capsys, ["run", "--config", name, "--seconds", "1", "--out", "r"], match)
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_a_config_file_larger_than_its_bound_is_refused(tmp_path, monkeypatch):
    import magnav_gym.config as CF

    monkeypatch.setattr(CF, "MAX_YAML_BYTES", 100)
    (tmp_path / "big.yaml").write_text("scenario:\n  horizon: 3.0\n" + "# padding\n" * 20)
    with pytest.raises(ConfigError, match="bytes, more than the 100 a YAML file"):
        make_config(tmp_path / "big.yaml")


def _pickled_recipe(tmp_path, kind: str):
    """A copy of a shipped PPO seed whose zip names a class from a foreign module (SB3 would unpickle it), or
    whose statistics are a vecnormalize.pkl."""
    import json
    import shutil
    import zipfile
    from pathlib import Path

    pytest.importorskip("stable_baselines3")
    import magnav_agents

    src = Path(magnav_agents.__file__).resolve().parent / "policies" / "ppo" / "seeds" / "seed0"
    dst = tmp_path / "pk" / "seed0"
    dst.mkdir(parents=True)
    for f in src.iterdir():
        shutil.copy(f, dst / f.name)
    if kind == "class":
        with zipfile.ZipFile(src / "model.zip") as zin:
            data = json.loads(zin.read("data"))
            data["policy_class"] = {":type:": "<class 'abc.ABCMeta'>", ":serialized:": "gAWV", "__module__": "x.y"}
            items = [(i, json.dumps(data).encode() if i.filename == "data" else zin.read(i.filename))
                     for i in zin.infolist()]
        with zipfile.ZipFile(dst / "model.zip", "w") as zout:
            for item, blob in items:
                zout.writestr(item, blob)
    else:
        (dst / "vecnormalize.json").rename(dst / "vecnormalize.pkl")
    return dst


@pytest.mark.parametrize("kind, match", [
    ("class", "a benchmark loads weights and JSON statistics only (it has no pickle option)"),
    ("statistics", "convert it once with `python -m magnav_agents.factory"),
])
def test_benchmark_checks_every_model_before_any_cell_runs(kind, match, tmp_path, capsys, monkeypatch):
    """Issue 25 §3 item 6: a pickled model was refused only after the scripted cells had run, with advice to
    pass a flag benchmark does not have."""
    import magnav_gym.experiments.units as U

    def no_work(unit):
        raise AssertionError("a benchmark cell ran before every model was checked")

    monkeypatch.setattr(U, "rollout_unit", no_work)
    monkeypatch.chdir(tmp_path)
    run = _pickled_recipe(tmp_path, kind)
    line = _one_line(capsys, ["benchmark", "--learned", f"pk={run.parent}/seed*", "--tasks", "bench", "--trials",
                              "2", "--no-sweep", "--out", "b"], match)
    assert "--learned pk:" in line and "or pass --allow-pickle" not in line
    assert "`magnav evaluate --allow-pickle`" not in line  # the advice names the command that has the flag, once
    assert not (tmp_path / "b").exists()


@pytest.mark.parametrize("argv", [
    ["reproduce", "--quick", "--no-learned"],  # was NotADirectoryError
    ["train", "--algo", "ppo", "--timesteps", "8192"],  # was NotADirectoryError
    ["run", "--seconds", "1"],
    ["benchmark", "--trials", "2", "--tasks", "bench", "--no-sweep"],
    ["calibrate", "calibration/example.yaml"],
])
@pytest.mark.parametrize("under", [False, True])
def test_out_naming_an_existing_file_is_refused_for_every_command(argv, under, tmp_path, capsys, monkeypatch):
    """fileio.output_dir, the one output rule: a file named by --out, or standing where one of its folders
    should be, is refused in one line before any work."""
    if argv[0] == "train":
        pytest.importorskip("stable_baselines3")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a-file").write_text("x")
    out = "a-file/sub" if under else "a-file"
    match = "a-file is a file, not a folder" if under else "a file of that name is in the way"
    _one_line(capsys, [*argv, "--out", out], match)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"] and (tmp_path / "a-file").read_text() == "x"


@pytest.mark.parametrize("argv", [
    ["run"],  # was gymnasium.error.Error
    ["evaluate", "--policy", "mode1", "--episodes", "2"],
    ["compare", "--trials", "2"],
    ["benchmark", "--trials", "2"],
    ["constrained", "--trials", "2"],
])
def test_a_negative_seed_is_refused_for_every_command(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _one_line(capsys, [*argv, "--seed", "-5"], "--seed -5: a non-negative integer")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("extra, argv, match", [
    ("popsize: 1000000000\n", [], "popsize = 1000000000: at most 1000"),  # DE would allocate 1e9 x n candidates
    ("bootstrap: 1000000000\n", [], "bootstrap = 1000000000: at most 1000"),
    ("maxiter: 100000000\n", [], "maxiter = 100000000: at most 10000"),
    ("", ["--bootstrap", "1000000000"], "--bootstrap 1000000000: at most 1000 replicates"),  # ran for ever
])
def test_calibrate_bounds_the_work_a_spec_may_ask_for(extra, argv, match, tmp_path, capsys, monkeypatch):
    from magnav_gym.experiments.calibrate import example_spec

    monkeypatch.chdir(tmp_path)
    spec = _calibration_spec(tmp_path, example_spec().parent / "example_log.csv")
    spec.write_text(spec.read_text().replace("popsize: 10\nmaxiter: 30\n", "") + extra)
    _one_line(capsys, ["calibrate", str(spec), "--out", "cal", *argv], match)
    assert not (tmp_path / "cal").exists()


def test_a_file_path_under_a_file_is_refused_naming_the_file(tmp_path, capsys, monkeypatch):
    """fileio.atomic_write, under every writer: was "[Errno 17] File exists: 'a-file'"."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a-file").write_text("x")
    _one_line(capsys, ["calibrate", "--example", "a-file/log.csv"], "a-file is a file, not a folder, so log.csv")
    assert (tmp_path / "a-file").read_text() == "x"


@pytest.mark.parametrize("text, match", [
    ("reward:\n  error_scale: 1.0e-200\n", "reward.error_scale = 1e-200: nearer 0 than any sensible value"),  # was
    ("reward:\n  normal_scale: 5.0e-324\n", "reward.normal_scale = 5e-324: nearer 0"),  # ZeroDivisionError
    ("plant:\n  mo:\n    susceptibility: 1.0e-200\n", "plant.mo.susceptibility = 1e-200: nearer 0"),
])
def test_numbers_nearer_zero_than_any_quantity_of_the_model_are_refused(text, match, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "c.yaml").write_text(text)
    _one_line(capsys, ["run", "--config", "c.yaml", "--seconds", "1", "--out", "r"], match)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.yaml"]
