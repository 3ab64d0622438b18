"""Test tiers. The default run is the fast tier (every test not marked ``slow``); ``--runslow`` adds the slow
tier (tests that start processes or clusters, or drive a whole experiment end to end). ``-m slow --runslow``
runs the slow tier alone, as ``.ci/run`` does after the fast one."""

import pytest


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False,
                     help="also run the tests marked slow (the end-to-end tier)")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: end-to-end or process-starting test; runs only with --runslow")
    config.addinivalue_line("markers", "stress(name): takes the NUMBA_BOUNDSCHECK subprocess conftest.STRESS_RUNS "
                                       "[name] from the stress_result fixture")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    slow = [it for it in items if it.get_closest_marker("slow") is not None]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [it for it in items if it.get_closest_marker("slow") is None]


# ---------------------------------------------------------------------------- shared expensive fixtures
# ------------------------------------------------------------- the NUMBA_BOUNDSCHECK stresses (slow tier)
# name: (script in tests/, arguments, timeout s), in the order they run. They run one after the other in a
# background thread from the end of collection, beside the rest of the session (most of their time is
# numba compiling with bounds checks, on the core the session leaves free), in one numba cache of their own
# (not the user's, and shared: a kernel is compiled with the checks once, not once per script; the lumen
# stresses call the same plant, field and feature kernels). A test marked ``@pytest.mark.stress(name)``
# takes its finished subprocess from the ``stress_result`` fixture.
STRESS_RUNS = {
    "lumen_core": ("stress_lumen_core.py", ["--frames", "600"], 1800),
    "lumen_kernels": ("stress_lumen_kernels.py", ["--points", "50000"], 900),
    "lumen_plant": ("stress_lumen_plant.py", ["--frames", "20"], 1800),
    "lumen_observation": ("stress_lumen_observation.py", ["--rounds", "10"], 900),
    "kernels": ("stress_kernels.py", ["--steps", "100000"], 1800),
}


class _StressRunner:
    def __init__(self, names):
        import tempfile
        import threading

        self.names = [n for n in STRESS_RUNS if n in names]
        self.root = tempfile.mkdtemp(prefix="magnav-boundscheck-")
        self.done = {n: threading.Event() for n in self.names}
        self.results: dict = {}
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        import os
        import subprocess
        import sys
        from pathlib import Path

        env = dict(os.environ, NUMBA_BOUNDSCHECK="1", NUMBA_CACHE_DIR=os.path.join(self.root, "numba"),
                   MAGNAV_CACHE_DIR=os.path.join(self.root, "tables"))
        for n in self.names:
            script, args, timeout = STRESS_RUNS[n]
            try:
                self.results[n] = subprocess.run([sys.executable, str(Path(__file__).with_name(script)), *args],
                                                 env=env, capture_output=True, text=True, timeout=timeout)
            except Exception as e:  # noqa: BLE001 - the test reports it
                self.results[n] = e
            self.done[n].set()

    def result(self, name):
        self.done[name].wait()
        r = self.results[name]
        if isinstance(r, Exception):
            raise r
        return r

    def close(self):
        import shutil

        self.thread.join(timeout=0 if all(e.is_set() for e in self.done.values()) else 5)
        shutil.rmtree(self.root, ignore_errors=True)


def _stress_name(item):
    m = item.get_closest_marker("stress")
    return None if m is None else m.args[0]


def pytest_collection_finish(session):
    names = {n for n in map(_stress_name, session.items) if n is not None}
    unknown = names - set(STRESS_RUNS)
    if unknown:
        raise pytest.UsageError(f"@pytest.mark.stress names {sorted(unknown)}: not in conftest.STRESS_RUNS")
    if names:
        session.config._magnav_stress = _StressRunner(names)


def pytest_sessionfinish(session):
    runner = getattr(session.config, "_magnav_stress", None)
    if runner is not None:
        runner.close()


@pytest.fixture
def stress_result(request):
    """The finished NUMBA_BOUNDSCHECK subprocess (``subprocess.CompletedProcess``) of the test's
    ``@pytest.mark.stress(name)``."""
    name = _stress_name(request.node)
    runner = getattr(request.config, "_magnav_stress", None)
    if name is None or runner is None:
        raise pytest.UsageError("stress_result needs @pytest.mark.stress(name) on the test")
    return runner.result(name)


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
