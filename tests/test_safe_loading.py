"""Loading a policy never runs code from the files beside it, unless the caller opts in."""

from __future__ import annotations

import base64
import io
import json
import pickle
import zipfile

import numpy as np
import pytest
from tiny_configs import PPO_YAML, SAC_YAML, replaced

pytest.importorskip("stable_baselines3")

from magnav_agents.factory import UnsafeFileError, load_agent  # noqa: E402
from magnav_agents.train import train  # noqa: E402



class _Payload:
    """Unpickling this creates a file: the marker that code from a file ran."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.fixture()
def trained(tiny_ppo_run):
    return tiny_ppo_run  # read only: tests that alter a file copy the run first (_copy_run)


def _rewrite_zip(src, dst, **replace):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = replace.get(item.filename, zin.read(item.filename))
            zout.writestr(item, data)


def _copy_run(trained, dst):
    dst.mkdir()
    for f in ("model.zip", "vecnormalize.json", "run.yaml"):
        (dst / f).write_bytes((trained / f).read_bytes())
    return dst


def test_safe_load_matches_the_sb3_load(trained):
    safe = load_agent(trained / "model.zip")
    full = load_agent(trained / "model.zip", allow_pickle=True)
    obs = np.random.default_rng(0).normal(0, 1, (5, safe.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_allclose(safe.predict(obs)[0], full.predict(obs)[0], atol=1e-6)


@pytest.mark.parametrize("algo, yaml_text", [("sac", SAC_YAML), ("ppo", PPO_YAML), ("tqc", SAC_YAML)])
def test_safe_load_of_a_gsde_policy_matches_the_sb3_load(algo, yaml_text, tmp_path):
    """gSDE (``use_sde: true``): the safe loader rebuilds the state-dependent actor; deterministic
    actions equal SB3's, and stochastic ones can be drawn (the noise matrix is sampled, not saved)."""
    (tmp_path / "hp.yaml").write_text(replaced(yaml_text, "  batch_size: 32\n", "  batch_size: 32\n  use_sde: true\n"))
    run = train(algo, config=tmp_path / "hp.yaml", out=tmp_path / "run", env_overrides={"scenario.horizon": 1.0},
                eval_every=0, checkpoint_every=10**9, progress=False, quiet=True)
    safe = load_agent(run / "model.zip")
    full = load_agent(run / "model.zip", allow_pickle=True)
    obs = np.random.default_rng(1).normal(0, 1, (5, safe.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_allclose(safe.predict(obs)[0], full.predict(obs)[0], atol=1e-6)
    noisy = safe.predict(obs, deterministic=False)[0]
    assert noisy.shape == (5, 2) and np.all(np.isfinite(noisy)) and np.all(np.abs(noisy) <= 1)


def test_safe_load_of_a_layernorm_critic_sac_matches_the_sb3_load(tmp_path):
    """``policy: LayerNormSACPolicy`` (magnav_agents.networks): the safe loader rebuilds that class, critics
    with their LayerNorms included, and its actions and Q-values equal those of SB3's own load."""
    import torch

    (tmp_path / "sac.yaml").write_text(replaced(SAC_YAML, "policy: MlpPolicy", "policy: LayerNormSACPolicy"))
    run = train("sac", config=tmp_path / "sac.yaml", out=tmp_path / "run", env_overrides={"scenario.horizon": 1.0},
                eval_every=0, checkpoint_every=10**9, progress=False, quiet=True)
    safe, full = load_agent(run / "model.zip"), load_agent(run / "model.zip", allow_pickle=True)
    assert type(safe.model.policy).__name__ == type(full.model.policy).__name__ == "LayerNormSACPolicy"
    assert sum(isinstance(m, torch.nn.LayerNorm) for m in safe.model.policy.critic.modules()) == 4  # 2 nets x 2
    obs = np.random.default_rng(2).normal(0, 1, (5, safe.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_allclose(safe.predict(obs)[0], full.predict(obs)[0], atol=1e-6)
    o, a = torch.as_tensor(obs), torch.zeros(5, 2)
    with torch.no_grad():
        for q_safe, q_full in zip(safe.model.policy.critic(o, a), full.model.policy.critic(o, a)):
            np.testing.assert_allclose(q_safe.numpy(), q_full.numpy(), atol=1e-6)


def test_safe_load_of_a_tqc_policy_matches_the_sb3_load(tmp_path):
    """TQC (sb3-contrib): the safe loader rebuilds its actor and its quantile critics (3 nets x 7 quantiles
    here) from the zip's JSON; actions and every critic's quantiles equal those of sb3-contrib's own load."""
    import torch

    (tmp_path / "tqc.yaml").write_text(replaced(SAC_YAML, "    net_arch: [16, 16]\n",
                                                        "    net_arch: [16, 16]\n    n_quantiles: 7\n    n_critics: 3\n"))
    run = train("tqc", config=tmp_path / "tqc.yaml", out=tmp_path / "run", env_overrides={"scenario.horizon": 1.0},
                eval_every=0, checkpoint_every=10**9, progress=False, quiet=True)
    safe, full = load_agent(run / "model.zip"), load_agent(run / "model.zip", allow_pickle=True)
    assert type(safe.model.policy).__name__ == type(full.model.policy).__name__ == "TQCPolicy"
    obs = np.random.default_rng(3).normal(0, 1, (5, safe.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_allclose(safe.predict(obs)[0], full.predict(obs)[0], atol=1e-6)
    o, a = torch.as_tensor(obs), torch.full((5, 2), 0.3)
    with torch.no_grad():
        q_safe, q_full = safe.model.policy.critic(o, a).numpy(), full.model.policy.critic(o, a).numpy()
    assert q_safe.shape == (5, 3, 7)
    np.testing.assert_allclose(q_safe, q_full, atol=1e-6)


def test_a_policy_class_outside_the_networks_list_is_refused(trained, tmp_path):
    """A zip naming a class of magnav_agents.networks that POLICIES does not list is not guessed at."""
    run = _copy_run(trained, tmp_path / "other")
    with zipfile.ZipFile(trained / "model.zip") as zf:
        data = json.loads(zf.read("data"))
    data["policy_class"] = {"__module__": "magnav_agents.networks",
                            "make_critic": "<function SomethingElse.make_critic at 0x7f00>"}
    _rewrite_zip(trained / "model.zip", run / "model.zip", data=json.dumps(data).encode())
    with pytest.raises(UnsafeFileError, match="magnav_agents.networks"):
        load_agent(run / "model.zip")


def test_a_crafted_vecnormalize_pickle_is_not_executed(trained, tmp_path):
    run = _copy_run(trained, tmp_path / "evil")
    (run / "vecnormalize.json").unlink()
    marker = tmp_path / "pwned"
    (run / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    with pytest.raises(UnsafeFileError, match="pickle"):
        load_agent(run / "model.zip")
    assert not marker.exists()


def test_a_crafted_serialized_entry_in_the_zip_is_not_executed(trained, tmp_path):
    run = _copy_run(trained, tmp_path / "evil")
    marker = tmp_path / "pwned"
    with zipfile.ZipFile(trained / "model.zip") as zf:
        data = json.loads(zf.read("data"))
    blob = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
    for key in ("observation_space", "lr_schedule", "policy_class"):  # entries SB3's load would unpickle
        data[key][":serialized:"] = blob
    _rewrite_zip(trained / "model.zip", run / "model.zip", data=json.dumps(data).encode())
    load_agent(run / "model.zip")  # loads: nothing serialised is used
    assert not marker.exists()
    data["policy_kwargs"] = {":type:": "<class 'dict'>", ":serialized:": blob}
    _rewrite_zip(trained / "model.zip", run / "model.zip", data=json.dumps(data).encode())
    with pytest.raises(UnsafeFileError, match="pickled"):
        load_agent(run / "model.zip")
    assert not marker.exists()


def test_crafted_weights_are_refused_by_weights_only_loading(trained, tmp_path):
    import torch

    run = _copy_run(trained, tmp_path / "evil")
    marker = tmp_path / "pwned"
    buf = io.BytesIO()
    torch.save({"x": _Payload(marker)}, buf)
    _rewrite_zip(trained / "model.zip", run / "model.zip", **{"policy.pth": buf.getvalue()})
    with pytest.raises(Exception, match="(?i)weights_only|unsupported|global"):
        load_agent(run / "model.zip")
    assert not marker.exists()


def test_magnav_evaluate_refuses_a_pickle_and_says_how_to_opt_in(trained, tmp_path, capsys):
    from magnav_gym.cli import main

    run = _copy_run(trained, tmp_path / "evil")
    (run / "vecnormalize.json").unlink()
    marker = tmp_path / "pwned"
    (run / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    rc = main(["evaluate", "--policy", str(run / "model.zip"), "--episodes", "2", "--out", str(tmp_path / "ev")])
    err = capsys.readouterr().err
    assert rc == 2 and "--allow-pickle" in err and not marker.exists()
    assert not (tmp_path / "ev").exists()  # nothing written
