"""Strict YAML configs: unknown keys, wrong types and non-physical values are rejected by name."""

from pathlib import Path

import pytest

from magnav_gym.config import ConfigError, EnvConfig, load_yaml, make_config, to_dict
from magnav_gym.envs.magnav_env import MagNavEnv
from magnav_gym.params import ParameterError, PlantParams, profile, replace

CONFIGS = sorted((Path(__file__).parent.parent / "configs" / "env").glob("*.yaml"))


def test_shipped_configs_load():
    assert CONFIGS, "configs/env/*.yaml missing"
    for path in CONFIGS:
        cfg = make_config(path)
        assert isinstance(cfg, EnvConfig)


def test_unknown_key_names_it_and_suggests(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("plant:\n  contact:\n    rolling_k00: 1.0e-4\n")
    with pytest.raises(ConfigError) as exc:
        make_config(p)
    msg = str(exc.value)
    assert "plant.contact.rolling_k00" in msg and "rolling_k0" in msg and "Valid keys" in msg


def test_yaml_float_without_dot(tmp_path):
    p = tmp_path / "f.yaml"
    p.write_text("reward:\n  normal_scale: 1e-6\nplant:\n  mo:\n    radius: 9e-4\n")
    cfg = make_config(p)
    assert cfg.reward.normal_scale == 1e-6 and cfg.plant.mo.radius == 9e-4


def test_wrong_type_rejected(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text("plant:\n  mo:\n    demagnetization: 3\n")
    with pytest.raises(ConfigError, match="plant.mo.demagnetization"):
        make_config(p)


def test_missing_file_clear_error():
    with pytest.raises(ConfigError, match="not found"):
        make_config("no/such/config.yaml")


@pytest.mark.parametrize("change, needle", [
    ({"mo.radius": -1e-3}, "MOParams.radius"),
    ({"mo.radius": 1.0}, "did you pass mm"),
    ({"magnet.magnetization": 1.3e9}, "polarisation"),
    ({"mo.density": 900.0}, "float"),
    ({"contact.dynamic_friction": 0.5}, "static_friction"),
    ({"drive.efficiency_x": 90.0}, "fraction"),
])
def test_non_physical_parameters_rejected(change, needle):
    with pytest.raises(ParameterError, match=needle):
        replace(profile("P"), **change)


def test_env_kwargs_errors_name_the_key():
    with pytest.raises(ConfigError, match="reward.normal_wieght"):
        MagNavEnv(overrides={"reward.normal_wieght": 1.0})
    with pytest.raises(ConfigError, match="unknown scenario"):
        MagNavEnv(scenario="nope")
    with pytest.raises(ConfigError, match="profile"):
        MagNavEnv(profile="Q")


def test_resolved_config_roundtrip(tmp_path):
    import yaml

    env = MagNavEnv(profile="R", scenario="sim", overrides={"plant.sensor.latency_frames": 1})
    d = env.resolved_config()
    p = tmp_path / "resolved.yaml"
    p.write_text(yaml.safe_dump(d))
    again = make_config(load_yaml(p))
    assert to_dict(again) == d
    assert again.plant.magnet.magnetization == 6e5 and again.scenario.amplitude == -0.03


def test_profile_r_differs_from_p_and_is_valid():
    assert profile("R").force_constant == pytest.approx(100 * PlantParams().force_constant)


def test_preset_names_replace_the_parts_of_a_resolved_config():
    base = make_config(overrides={"action.mode": "incremental"})
    sim = make_config(base, scenario_name="sim")
    assert sim.scenario.amplitude == -0.03 and sim.action.mode == "incremental"
    r = make_config(base, profile_name="R")
    assert r.plant.magnet.magnetization == 6e5
