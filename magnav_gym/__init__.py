"""magnav-gym: Gymnasium environments for a magnetically dragged soft microrobot (Guerra et al. 2026).

``import magnav_gym`` registers ``MagNav-v0``. The plant is usable without the env:
``magnav_gym.physics.plant_step``, ``magnav_gym.physics.field_H``, ``magnav_gym.physics.magnetic_force``.
"""

from ._kernel_cache import invalidate_stale_cache

invalidate_stale_cache()  # before any compiled kernel is loaded from numba's cache

from .registration import ENV_ID, register_envs  # noqa: E402

__version__ = "0.2.0"


# Beyond the kernel sources (every one of which counts), the files that decide numerical results: parameter
# and config defaults, scenarios, metrics, the envs, controllers, and how experiments roll out; and the YAML
# files those read (gains, env presets, tasks, the benchmark suite, lumens).
RESULT_SOURCES = ("params.py", "config.py", "scenarios.py", "metrics.py", "envs/*.py", "physics/*.py",
                  "controllers/*.py", "experiments/rollout.py", "experiments/units.py")
RESULT_CONFIGS = ("controllers/*.yaml", "env/*.yaml", "tasks/*.yaml", "lumen_tasks/*.yaml", "lumens/*.yaml",
                  "benchmark.yaml")


def result_sources() -> dict:
    """The files ``code_version`` hashes, relative: {"package": [under magnav_gym/], "configs": [under the
    config root]}; the package list is a superset of the kernel cache's (``_kernel_cache.kernel_sources``)."""
    from pathlib import Path

    from ._kernel_cache import kernel_sources
    from .config import config_root

    root, croot = Path(__file__).resolve().parent, config_root()
    pkg = set(kernel_sources(root)) | {p.relative_to(root).as_posix() for g in RESULT_SOURCES for p in root.glob(g)}
    cfg = {p.relative_to(croot).as_posix() for g in RESULT_CONFIGS for p in croot.glob(g)}
    return {"package": sorted(pkg), "configs": sorted(cfg)}


def code_version() -> str:
    """The package version plus a hash of the sources that decide numerical results (``result_sources``):
    stored with cached results and output records, so that results computed by other code, or under other
    defaults, are recomputed instead of mixed in, and a ``--resume`` across such a change is refused."""
    import hashlib
    from pathlib import Path

    from ._kernel_cache import files_hash
    from .config import config_root

    import os

    root, croot = Path(__file__).resolve().parent, config_root()
    # asked for at every cached-result read and write: recomputed when one of its files or a folder holding
    # them changes (within a process the loaded code is fixed; the YAML files are read at run time)
    was = _VERSION_CACHE.get((root, croot))
    if was is not None and was[0] == _stat_key(was[1]):
        return was[2]
    src = result_sources()
    h = files_hash(root, src["package"]) + files_hash(croot, src["configs"])
    version = f"{__version__}+{hashlib.sha1(h.encode()).hexdigest()[:12]}"
    files = [os.path.join(root, r) for r in src["package"]] + [os.path.join(croot, r) for r in src["configs"]]
    files += sorted({os.path.dirname(f) for f in files})
    _VERSION_CACHE[(root, croot)] = (_stat_key(files), files, version)
    return version


def _stat_key(files: list) -> tuple:
    import os

    out = []
    for f in files:
        try:
            st = os.stat(f)
            out.append((st.st_mtime_ns, st.st_size))
        except OSError:
            out.append(None)
    return tuple(out)


_VERSION_CACHE: dict = {}


register_envs()

__all__ = ["ENV_ID", "__version__", "code_version", "register_envs", "result_sources"]
