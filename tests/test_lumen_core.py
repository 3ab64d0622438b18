"""LumenCore's compiled bookkeeping (envs/lumen_core.py ``_pre_step`` / ``_post_step``): bounds under
NUMBA_BOUNDSCHECK (slow). Its results are covered by tests/test_lumen_env.py (the single env, the vector env
against N single envs)."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.mark.slow
def test_core_kernels_stay_in_bounds_under_numba_boundscheck(boundscheck_env):
    import os
    import subprocess
    import sys

    script = Path(__file__).with_name("stress_lumen_core.py")
    env = boundscheck_env
    res = subprocess.run([sys.executable, str(script), "--frames", "600"], env=env, capture_output=True,
                         text=True, timeout=1800)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    assert "in bounds" in res.stdout and "refills" in res.stdout
