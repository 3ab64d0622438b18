"""Test tiers. The default run is the fast tier (every test not marked ``slow``); ``--runslow`` adds the slow
tier (tests that start processes or clusters, or drive a whole experiment end to end). ``-m slow --runslow``
runs the slow tier alone, as ``.ci/run`` does after the fast one."""

import pytest


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False,
                     help="also run the tests marked slow (the end-to-end tier)")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: end-to-end or process-starting test; runs only with --runslow")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    slow = [it for it in items if it.get_closest_marker("slow") is not None]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [it for it in items if it.get_closest_marker("slow") is None]


# ---------------------------------------------------------------------------- shared expensive fixtures
@pytest.fixture(scope="session")
def boundscheck_env(tmp_path_factory):
    """The environment of the NUMBA_BOUNDSCHECK stress subprocesses: bounds checks on, and one numba cache
    for the session that none of them shares with the user's (a kernel compiled with the checks is compiled
    once, not once per stress script: they call the same plant, field and feature kernels)."""
    import os

    root = tmp_path_factory.mktemp("boundscheck")
    return dict(os.environ, NUMBA_BOUNDSCHECK="1", NUMBA_CACHE_DIR=str(root / "numba"),
                MAGNAV_CACHE_DIR=str(root / "tables"))


@pytest.fixture(scope="session")
def fitted_example(tmp_path_factory):
    """A fresh synthetic bench log (as shipped, regenerated here) and the fit of the shipped spec to it: one fit
    per session, shared by the calibration tests that read it."""
    from tiny_configs import replaced

    from magnav_gym.experiments import calibrate as C

    d = tmp_path_factory.mktemp("cal")
    log = C.make_example_log(d / "example_log.csv")
    spec = d / "spec.yaml"
    spec.write_text(replaced(C.example_spec().read_text(), "log: example_log.csv", f"log: {log}"))
    out = C.calibrate(spec, out=d / "fit", quiet=True, progress=False)
    return log, out


@pytest.fixture(scope="session")
def tiny_ppo_run(tmp_path_factory):
    """A PPO run of the tiny recipe (tests/tiny_configs.py), 256 steps on 1-s episodes, checkpoints and
    evaluations every 128 steps: trained once per session for the tests that need a finished run."""
    from tiny_configs import PPO_YAML

    from magnav_agents.train import train

    d = tmp_path_factory.mktemp("tiny-ppo")
    (d / "ppo.yaml").write_text(PPO_YAML)
    return train("ppo", config=d / "ppo.yaml", out=d / "run", env_overrides={"scenario.horizon": 1.0},
                 checkpoint_every=128, eval_every=128, eval_episodes=2, progress=False, quiet=True)
