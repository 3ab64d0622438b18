"""magnav-gym: Gymnasium environments for a magnetically dragged soft microrobot (Guerra et al. 2026).

``import magnav_gym`` registers ``MagNav-v0``. The plant is usable without the env:
``magnav_gym.physics.plant_step``, ``magnav_gym.physics.field_H``, ``magnav_gym.physics.magnetic_force``.
"""

from ._kernel_cache import invalidate_stale_cache

invalidate_stale_cache()  # before any compiled kernel is loaded from numba's cache

from .registration import ENV_ID, register_envs  # noqa: E402

__version__ = "0.2.0"


def code_version() -> str:
    """The package version plus a hash of the sources that decide numerical results (physics, env core,
    references, parameters, controllers and their gains files, metrics): stored with cached results, so that
    results computed by other code are recomputed instead of mixed in."""
    import hashlib
    from pathlib import Path

    from .config import config_root

    root = Path(__file__).resolve().parent
    h = hashlib.sha1()
    for rel in sorted(["params.py", "scenarios.py", "metrics.py", "envs/core.py", "envs/spaces.py", "envs/reward.py",
                       *(f"physics/{p.name}" for p in (root / "physics").glob("*.py")),
                       *(f"controllers/{p.name}" for p in (root / "controllers").glob("*.py"))]):
        h.update(rel.encode())
        h.update((root / rel).read_bytes())
    for p in sorted((config_root() / "controllers").glob("*.yaml")):  # the scripted controllers' gains
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return f"{__version__}+{h.hexdigest()[:12]}"

register_envs()

__all__ = ["ENV_ID", "__version__", "code_version", "register_envs"]
