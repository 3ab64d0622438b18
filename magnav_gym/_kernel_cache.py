"""Keep numba's on-disk cache of the compiled kernels consistent with the sources.

numba's ``cache=True`` checks only the source file of the function it loads. A cached kernel that calls a
kernel from another file (``envs.core._step_serial`` calls ``physics.plant._advance_one``) keeps the old
callee after that file changes: an edited plant would silently run its previous version in the single
env while the threaded path ran the new one. So, before any kernel is loaded, this compares a hash of
every kernel source with the one stored beside the cache and, when they differ, deletes the package's
cache files (numba then recompiles, ~20 s once)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_ROOT = Path(__file__).resolve().parent
STAMP = "magnav_kernels.sha1"  # in <root>/__pycache__/


def kernel_sources(root: Path = _ROOT) -> list[str]:
    """The source files of ``root`` (relative, posix) that define a numba kernel."""
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*.py")
                  if p.name != "_kernel_cache.py" and b"njit(" in p.read_bytes())


def files_hash(root: Path, rels) -> str:
    """sha1 over the files ``rels`` under ``root``, names and contents, in sorted order: the one hash function
    behind both the kernel cache's stamp and ``magnav_gym.code_version`` (so the two cannot disagree on how a
    file counts)."""
    h = hashlib.sha1()
    for rel in sorted(set(rels)):
        h.update(str(rel).encode())
        h.update((root / rel).read_bytes())
    return h.hexdigest()


def sources_hash(root: Path = _ROOT) -> str:
    """sha1 over every source file of ``root`` that defines a numba kernel (names and contents)."""
    return files_hash(root, kernel_sources(root))


def invalidate_stale_cache(root: Path = _ROOT) -> bool:
    """Delete the numba cache files under ``root`` if any kernel source changed since they were written.
    Returns True if files were deleted. Best effort: a read-only install is left as it is."""
    want = sources_hash(root)
    stamp = root / "__pycache__" / STAMP
    try:
        if stamp.is_file() and stamp.read_text().strip() == want:
            return False
        stale = [f for d in root.rglob("__pycache__") for f in d.iterdir() if f.suffix in (".nbi", ".nbc")]
        for f in stale:
            f.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_suffix(f".{os.getpid()}.tmp")  # processes importing at once do not share it
        tmp.write_text(want + "\n")
        tmp.replace(stamp)
        return bool(stale)
    except OSError:
        return False
