"""Memory safety of the compiled kernels and of the buffers they index.

* The camera noise each env sees is exactly its own stream, frame after frame, across resets with and
  without options and across block boundaries (the 0.1.0 overrun read another env's noise or memory past
  the block after a reset; these tests fail on that code).
* Every kernel runs a long stress under ``NUMBA_BOUNDSCHECK=1`` in a fresh numba cache (a warm cache
  would hold kernels compiled without the checks).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from magnav_gym.envs.core import NOISE_BLOCK, episode_streams
from magnav_gym.envs.magnav_env import MagNavEnv
from magnav_gym.envs.vector_env import MagNavVectorEnv
from magnav_gym.physics import plant as P


def _stream(seed: int, frames: int) -> np.ndarray:
    """The first ``frames`` standard-normal pairs of an episode seed's noise stream, as the env draws them."""
    rng = episode_streams(seed)[1]
    blocks = -(-frames // NOISE_BLOCK)
    return np.concatenate([rng.standard_normal((NOISE_BLOCK, 2)) for _ in range(blocks)])[:frames]


def _drawn_z(core, i: int) -> np.ndarray:
    """The standard normal behind env i's last camera sample."""
    x = core.state[i, P.S_X]
    return (core.cam[i, 0, 0] - x) / core._sigma[i, 0]


def test_single_env_noise_is_its_stream_across_resets():
    # the reproduction: two steps, a reset with options (continuing the stream), then resets
    env = MagNavEnv()
    core = env.core
    seen = []
    env.reset(seed=0)
    seen.append(_drawn_z(core, 0))
    for _ in range(2):
        env.step(np.zeros(2))
        seen.append(_drawn_z(core, 0))
    env.reset(options={"x0": 0.05})
    seen.append(_drawn_z(core, 0))
    for _ in range(2000):
        _, _, term, trunc, _ = env.step(np.zeros(2))
        seen.append(_drawn_z(core, 0))
        assert core._noise.pos[0] <= NOISE_BLOCK
        if term or trunc:
            env.reset()
            seen.append(_drawn_z(core, 0))
    want = _stream(0, len(seen))[:, 0]
    np.testing.assert_allclose(seen, want, rtol=0, atol=1e-6)


def test_vector_env_noise_is_each_envs_stream_with_autoreset_and_options():
    for n in (3, P.PARALLEL_THRESHOLD + 2):  # the serial and the threaded step path
        venv = MagNavVectorEnv(n, overrides={"scenario.horizon": 2.0})  # 60 frames: many autoresets
        core = venv.core
        venv.reset(seed=100)
        seen = [[_drawn_z(core, i)] for i in range(n)]
        rng = np.random.default_rng(1)
        for k in range(1300):  # > 2 noise blocks per env
            venv.step(rng.uniform(-0.2, 0.2, (n, 2)))
            for i in range(n):
                seen[i].append(_drawn_z(core, i))  # an autoreset step draws the reset frame instead
            if k % 211 == 0:  # partial resets with options continue the streams
                mask = rng.random(n) < 0.5
                venv.reset(options={"reset_mask": mask, "x0": 0.01})
                for i in np.flatnonzero(mask):
                    seen[i].append(_drawn_z(core, i))
            assert core._noise.pos.max() <= NOISE_BLOCK
        for i in range(n):
            want = _stream(100 + i, len(seen[i]))[:, 0]
            np.testing.assert_allclose(seen[i], want, rtol=0, atol=1e-6, err_msg=f"N={n}, env {i}")


@pytest.mark.slow
@pytest.mark.stress("kernels")
def test_kernels_stay_in_bounds_under_numba_boundscheck(stress_result):
    res = stress_result
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    assert "total" in res.stdout


def test_a_changed_kernel_source_invalidates_the_whole_numba_cache(tmp_path):
    """numba's cache checks only the file of the function it loads; a cached caller in another file would
    keep an edited callee's old code. magnav_gym clears the package's cache when any kernel source changes."""
    from magnav_gym._kernel_cache import invalidate_stale_cache

    (tmp_path / "sub").mkdir()
    kernel = tmp_path / "sub" / "kern.py"
    kernel.write_text("@nb.njit(cache=True)\ndef f(x):\n    return x\n")
    (tmp_path / "plain.py").write_text("x = 1\n")
    cache = tmp_path / "sub" / "__pycache__"
    cache.mkdir()
    caller = tmp_path / "__pycache__"
    caller.mkdir()
    (caller / "core._step-1.py311.nbi").write_bytes(b"old")
    assert invalidate_stale_cache(tmp_path)  # no stamp yet: whatever is cached is of unknown sources
    assert not (caller / "core._step-1.py311.nbi").exists()
    (caller / "core._step-1.py311.nbi").write_bytes(b"new")
    assert not invalidate_stale_cache(tmp_path)  # sources unchanged: the cache is kept
    (tmp_path / "plain.py").write_text("x = 2\n")
    assert not invalidate_stale_cache(tmp_path)  # a file without kernels does not count
    kernel.write_text("@nb.njit(cache=True)\ndef f(x):\n    return 2 * x\n")
    assert invalidate_stale_cache(tmp_path) and not (caller / "core._step-1.py311.nbi").exists()


def test_code_version_counts_every_kernel_source_and_the_config_defaults(tmp_path, monkeypatch):
    """One hash function behind both the kernel cache and code_version (the key of cached results and of
    --resume): every file that invalidates the kernels also changes code_version, and so does a default in
    config.py, which has no kernel (issue 25 §4: a changed default did not invalidate a resumed reproduce)."""
    import shutil

    import magnav_gym
    from magnav_gym import _kernel_cache as K

    pkg = Path(magnav_gym.__file__).resolve().parent
    src = magnav_gym.result_sources()
    assert set(K.kernel_sources(pkg)) <= set(src["package"])
    assert {"config.py", "params.py", "physics/plant.py", "envs/core.py"} <= set(src["package"])
    assert {"controllers/mode3.yaml", "benchmark.yaml"} <= set(src["configs"])
    assert K.sources_hash(pkg) == K.files_hash(pkg, K.kernel_sources(pkg))

    copy = tmp_path / "magnav_gym"
    for rel in src["package"]:
        (copy / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(pkg / rel, copy / rel)
    monkeypatch.setattr(magnav_gym, "__file__", str(copy / "__init__.py"))
    before = magnav_gym.code_version()
    kernels_before = K.sources_hash(copy)
    with open(copy / "config.py", "a") as f:
        f.write("\n# a changed default\n")
    assert magnav_gym.code_version() != before and K.sources_hash(copy) == kernels_before
    changed = magnav_gym.code_version()
    with open(copy / "physics" / "plant.py", "a") as f:
        f.write("\n# a changed kernel file\n")
    assert K.sources_hash(copy) != kernels_before and magnav_gym.code_version() != changed
