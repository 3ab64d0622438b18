"""LumenCore's compiled bookkeeping (envs/lumen_core.py ``_pre_step`` / ``_post_step``): bounds under
NUMBA_BOUNDSCHECK (slow). Its results are covered by tests/test_lumen_env.py (the single env, the vector env
against N single envs)."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.mark.slow
@pytest.mark.stress("lumen_core")
def test_core_kernels_stay_in_bounds_under_numba_boundscheck(stress_result):
    res = stress_result
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    assert "in bounds" in res.stdout and "refills" in res.stdout
