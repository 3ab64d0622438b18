"""The paper presets of the scripted controllers (issue 22): their structure (R_x on the measured error alone),
their gains read strictly from configs/controllers/, their names resolved wherever a controller is named, and
the late-window load metric NMax_late."""

import dataclasses
import math

import numpy as np
import pytest

from magnav_gym import metrics
from magnav_gym.config import ConfigError, config_root, make_config
from magnav_gym.controllers import POLICIES, Mode1, Mode2, Mode3, make_policy, policy_from_file
from magnav_gym.controllers import gains as G
from magnav_gym.params import UserInputError
from magnav_gym.physics import plant as P

PAPER = ("mode1-paper", "mode2-paper", "mode3-paper")
KINDS = {"mode1": Mode1, "mode2": Mode2, "mode3": Mode3}


def _observations(pol, k=24, n=3, x_ref_dot_scale=1.0):
    """A plausible measured sequence (MO lagging a sine by ~1 mm, the magnet at the mode's start tilt and at
    an offset inside its rate window's reach of the usable branch), in pol's observation layout: (k, n, L)."""
    lead = -3e-3 if pol.kind == "mode2" else 2e-3
    lay = pol.layout
    obs = np.zeros((k, n, len(lay)))
    w = 2 * math.pi * 0.25
    for j in range(k):
        t = j / 30 + np.arange(n) * 0.7
        x_ref = 0.018 * np.sin(w * t)
        x_cam = 0.018 * np.sin(w * (t - 0.04)) + 1e-5 * np.cos(7 * t)
        vals = {"x_ref": x_ref, "x_ref_dot": x_ref_dot_scale * 0.018 * w * np.cos(w * t), "x_cam": x_cam,
                "x_m": x_cam + lead, "theta_m": np.full(n, pol.initial_theta), "phi_cam": np.zeros(n)}
        for name, v in vals.items():
            obs[j, :, lay.index[name]] = v / lay.scales[lay.index[name]]
    return obs


def _actions(pol, obs):
    state, out = None, []
    for j, o in enumerate(obs):
        a, state = pol.predict(o, state, episode_start=np.full(len(o), j == 0))
        out.append(a)
    return np.stack(out)


def _with_friction_model(pol, factor):
    """pol with its internal model's rolling resistance (k_r0, gamma) and drag scaled by ``factor``."""
    p = pol.plant
    pol.plant = dataclasses.replace(
        p, contact=dataclasses.replace(p.contact, rolling_k0=factor * p.contact.rolling_k0,
                                       rolling_gamma=factor * p.contact.rolling_gamma),
        fluid=dataclasses.replace(p.fluid, drag_coefficient=factor * p.fluid.drag_coefficient))
    return pol


@pytest.mark.parametrize("mode", ["mode2", "mode3"])
def test_paper_presets_have_no_friction_feedforward(mode):
    """The friction/drag model enters today's modes only through E6's feed-forward: changing it in the
    controller's internal model changes mode2/mode3's actions and leaves the paper presets' bit for bit."""
    cfg = make_config()
    obs = _observations(make_policy(mode, cfg))
    base = {name: _actions(make_policy(name, cfg), obs) for name in (mode, f"{mode}-paper")}
    moved = {name: _actions(_with_friction_model(make_policy(name, cfg), 3.0), obs) for name in base}
    assert np.abs(moved[mode] - base[mode]).max() > 1e-4
    np.testing.assert_array_equal(moved[f"{mode}-paper"], base[f"{mode}-paper"])


@pytest.mark.parametrize("name", PAPER)
def test_paper_presets_use_the_reference_speed_only_through_the_error_rate(name):
    """With k_d = 0 the reference speed x*' has no way in but a feed-forward: a preset's actions do not
    depend on it (today's mode2/mode3 do, through tanh(x*'/v0) k_r N/r)."""
    cfg = make_config()
    kw = {} if name == "mode1-paper" else {"k_d": 0.0}
    pol = make_policy(name, cfg, **kw)
    a = _actions(pol, _observations(pol))
    b = _actions(make_policy(name, cfg, **kw), _observations(pol, x_ref_dot_scale=-2.0))
    np.testing.assert_array_equal(a, b)
    if name != "mode1-paper":
        today = make_policy(name.removesuffix("-paper"), cfg, k_d=0.0)
        c = _actions(today, _observations(today))
        d = _actions(make_policy(name.removesuffix("-paper"), cfg, k_d=0.0), _observations(today, x_ref_dot_scale=-2.0))
        assert np.abs(c - d).max() > 1e-4


def test_gains_come_from_the_shipped_yaml_files():
    for name in POLICIES:
        path = G.preset_path(name)
        assert path.parent == config_root() / "controllers" and path.is_file()
        assert make_policy(name).gains == G.load_gains(path)
    m3 = make_policy("mode3-paper")
    assert (m3.feedforward, m3.k_p, m3.k_i, m3.k_d) == (False, 2.4e-5 * m3.fs, 2e-5 * m3.fs, 1.2e-6 * m3.fs)
    assert m3.n_star == pytest.approx(1.1e-6 * m3.fs)
    m2 = make_policy("mode2-paper")
    assert math.degrees(m2.theta_2) == pytest.approx(58.0, abs=1.0)  # the fixed tilt of today's mode 2
    assert (m2.feedforward, m2.k_p, m2.k_i, m2.k_d) == (False, 4.4e-5, 4.5e-5, 2.2e-6)
    m1 = make_policy("mode1-paper")
    assert (m1.k_p, m1.k_i) == (-0.35, 0.8)
    # today's modes: the classes' defaults are their files, the feed-forward on
    assert Mode3().gains == G.load_preset("mode3") and Mode3().feedforward and Mode2().v0 == 2e-3
    assert Mode1().k_p == 1.0


def test_shipped_gains_found_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    G.load_preset.cache_clear()
    assert make_policy("mode2-paper").gains.n_target == 1.9e-6
    assert policy_from_file("configs/controllers/mode3_paper.yaml").gains == G.load_preset("mode3-paper")


def _write(tmp_path, text):
    f = tmp_path / "gains.yaml"
    f.write_text(text)
    return f


def _paper3_text():
    return (config_root() / "controllers" / "mode3_paper.yaml").read_text()


def test_a_gains_file_drives_the_controller(tmp_path):
    f = _write(tmp_path, _paper3_text().replace("k_p: 2.4e-5", "k_p: 3e-5"))
    pol = policy_from_file(f)
    assert isinstance(pol, Mode3) and pol.k_p == pytest.approx(3e-5 * pol.fs) and pol.name == str(f)


@pytest.mark.parametrize("edit, words", [
    (("k_p: 2.4e-5", "k_pp: 2.4e-5"), ["unknown config key 'k_pp'", "Did you mean 'k_p'"]),
    (("k_p: 2.4e-5", "k_p: -2.4e-5"), ["k_p = -2.4e-05", "must be >= 0"]),
    (("k_i: 2.0e-5", "k_i: .nan"), ["k_i = nan", "finite"]),
    (("k_d: 1.2e-6", "# k_d: 1.2e-6"), ["missing key(s) ['k_d']"]),
    (("feedforward: false", "feedforward: false\nv0: 2e-3"), ["v0", "no effect with feedforward: false"]),
    (("feedforward: false", "feedforward: true"), ["v0 is missing"]),
    (("n_star: 1.1e-6", "n_star: 4e-6"), ["n_star", "below n_max"]),
    (("controller: mode3", "controller: mode4"), ["'controller' must be one of"]),
    (("k_f: 0.5", "k_f: fast"), ["k_f", "expected a number"]),
])
def test_bad_gains_files_are_refused_naming_the_key(tmp_path, edit, words):
    text = _paper3_text()
    assert edit[0] in text
    f = _write(tmp_path, text.replace(edit[0], edit[1]))
    with pytest.raises(ConfigError) as exc:
        G.load_gains(f)
    assert str(f) in str(exc.value) and all(w in str(exc.value) for w in words), str(exc.value)


def test_constructor_overrides_are_checked():
    with pytest.raises(UserInputError, match="unknown gain"):
        make_policy("mode3-paper", n_sta=1e-6)
    with pytest.raises(UserInputError, match="k_i"):
        make_policy("mode2-paper", k_i=-1.0)
    with pytest.raises(UserInputError, match="gains of a mode2 controller"):
        Mode3(gains=G.load_preset("mode2-paper"))
    with pytest.raises(UserInputError, match="by keyword"):
        Mode3(None, 1.1e-6)  # the old positional n_star
    pol = make_policy("mode3-paper", n_star=np.array([0.9e-6, 1.2e-6]))  # one N* per env, as the sweeps pass
    assert pol.n_star.shape == (2,)


@pytest.mark.parametrize("name", ["mode2-paper", "mode3-paper"])
def test_per_env_gains_equal_separate_runs(name):
    """One R_x gain per env (as a sweep or a calibration would batch candidates) gives each env the run it
    gets with that gain alone."""
    from magnav_gym.experiments.rollout import rollout, trial_seeds

    cfg, seeds = {"scenario": {"horizon": 1.0}}, trial_seeds(8, 2)
    k_p = np.array([2.4e-5, 4e-5])
    both = rollout(make_policy(name, cfg, k_p=k_p, k_i=np.array([2e-5, 5e-5])), cfg, seeds).metrics["Er"]
    alone = [rollout(make_policy(name, cfg, k_p=k_p[i], k_i=[2e-5, 5e-5][i]), cfg, seeds[i:i + 1]).metrics["Er"][0]
             for i in range(2)]
    np.testing.assert_array_equal(both, alone)
    assert both[0] != both[1]


@pytest.mark.parametrize("name", ["mode3", "mode3-paper"])
def test_per_env_load_targets_start_each_env_at_its_own_pose(name):
    """N* per env (the Figure 9 sweep and a calibration batch give one per env): each env starts at its own N*'s
    lowest-load pose and runs as it would alone. (Every env used to start at the smallest N*'s pose.)"""
    from magnav_gym.experiments.rollout import rollout, trial_seeds

    cfg, seeds = {"scenario": {"horizon": 1.0}}, trial_seeds(8, 2)
    n_star = np.array([0.7e-6, 2.4e-6])
    pol = make_policy(name, cfg, n_star=n_star)
    th = pol.reset_options()["theta0"]
    assert len(th) == 2 and th[0] != th[1]  # two targets, two start tilts
    both = rollout(pol, cfg, seeds).metrics
    for i in range(2):
        alone = rollout(make_policy(name, cfg, n_star=float(n_star[i])), cfg, seeds[i:i + 1]).metrics
        for k in ("Er", "NMax"):
            assert both[k][i] == alone[k][0], (k, i)


@pytest.mark.parametrize("name", PAPER)
def test_preset_names_resolve_wherever_a_controller_is_named(name):
    from magnav_gym.experiments.evaluate import evaluate, load_policy
    from magnav_gym.experiments.units import make_unit_policy

    cfg = make_config()
    kind = KINDS[name.removesuffix("-paper")]
    for pol in (load_policy(name, cfg), make_unit_policy({"kind": "scripted", "name": name}, cfg)):
        assert type(pol) is kind and pol.name == name and pol.gains == G.load_preset(name)
    res = evaluate(name, episodes=2, overrides={"scenario.horizon": 0.6}, progress=False, quiet=True)
    s = res["summary"]
    assert res["policy"] == name and all(np.isfinite(s[k]["mean"]) for k in ("Er", "NMax", "NMax_late"))


def test_unknown_scripted_name_lists_the_presets():
    with pytest.raises(UserInputError) as exc:
        make_policy("mode3-papr")
    assert "mode3-paper" in str(exc.value)


# ------------------------------------------------------------------------------------- NMax_late
def test_nmax_late_on_a_hand_made_trace():
    """Frames of 0.1 s: the start peak (frame 0) and a later one at frame 7; NMax_late takes the peak of the
    frames starting at t >= 0.5 s (frames 5..), NaN for an episode that ends before."""
    T = 0.1
    peaks = [3e-6, 1e-6, 0.5e-6, 0.5e-6, 0.5e-6, 0.8e-6, 0.6e-6, 1.7e-6, 0.4e-6, 0.3e-6]
    log = np.zeros((len(peaks), 2, len(P.DIAG_FIELDS)))
    log[:, 0, P.D_N_MAX] = peaks
    log[:, 1, P.D_N_MAX] = [2e-6] * 5 + [1e-6] * 5  # the frame right at 0.5 s counts
    m = metrics.compute(log, T)
    assert m["NMax"][0] == 3e-6 and m["NMax_late"][0] == 1.7e-6
    assert m["NMax_late"][1] == 1e-6
    short = metrics.compute(log[:5], T)  # 0.5 s exactly: no frame starts at t >= 0.5 s
    assert np.all(np.isnan(short["NMax_late"])) and short["NMax"][0] == 3e-6
    assert metrics.compute(log[:6], T)["NMax_late"][0] == 0.8e-6
    acc = metrics.MetricAccumulator(2, T)
    for row in log:
        acc.update(row)
    acc.reset([0])  # a reset episode starts its window again
    for row in log[:6]:
        acc.update(row)
    assert acc.result()["NMax_late"][0] == 0.8e-6


def test_nmax_late_in_the_env_episode_metrics():
    from magnav_gym.envs.magnav_env import MagNavEnv

    env = MagNavEnv(config={"scenario": {"horizon": 1.0}, "randomization": {"enabled": False}})
    env.reset(seed=0)
    done, info = False, {}
    while not done:
        _, _, term, trunc, info = env.step(np.array([0.0, 0.0], dtype=np.float32))
        done = term or trunc
    m = info["metrics"]
    assert set(metrics.KEYS) <= set(m)
    assert 0 < m["NMax_late"] <= m["NMax"]


def test_a_gains_file_is_part_of_the_code_version(tmp_path, monkeypatch):
    """Cached results (reproduce's chunks, --resume) are keyed by code_version: editing a controller's
    gains file must invalidate them as editing its code does."""
    import shutil

    import magnav_gym
    import magnav_gym.config as C

    shutil.copytree(config_root() / "controllers", tmp_path / "controllers")
    monkeypatch.setattr(C, "config_root", lambda: tmp_path)
    before = magnav_gym.code_version()
    f = tmp_path / "controllers" / "mode3_paper.yaml"
    f.write_text(f.read_text().replace("k_p: 2.4e-5", "k_p: 2.5e-5"))
    assert magnav_gym.code_version() != before
