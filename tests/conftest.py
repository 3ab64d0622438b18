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
