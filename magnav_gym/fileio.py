"""Atomic file output: every result file is written to a temporary name in its folder, flushed, and renamed,
so a crash or a kill never leaves half a file under the real name (``os.replace`` is atomic on POSIX and
Windows within one file system). Used by every writer in the package.
"""

from __future__ import annotations

import io
import os
from collections.abc import Callable
from pathlib import Path

from .params import UserInputError


def atomic_write(path: str | os.PathLike, write: Callable[[io.BufferedWriter], None]) -> Path:
    """Call ``write(fh)`` on a temporary file beside ``path``, then rename it to ``path``."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    finally:
        if tmp.exists():
            tmp.unlink()
    return p


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    return atomic_write(path, lambda fh: fh.write(data))


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def save_npz(path: str | os.PathLike, **arrays) -> Path:
    """``numpy.savez`` atomically (read back with ``np.load(..., allow_pickle=False)``)."""
    import numpy as np

    return atomic_write(path, lambda fh: np.savez(fh, **arrays))


def save_figure(fig, path: str | os.PathLike, dpi: int = 110) -> Path:
    """Save a matplotlib figure as PNG atomically and close it."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png")
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


class OutputError(UserInputError):
    """An output folder cannot be used (not writable, or a file is in the way)."""


def output_dir(out: str | os.PathLike | None, default_prefix: str, overwrite: bool = False,
               root: str = "results") -> Path:
    """The folder a command writes into, checked before any work is done.

    ``out=None``: a new folder ``<root>/<default_prefix>-<YYYYmmdd-HHMMSS>`` (unique per run, so earlier
    results are never overwritten). An existing non-empty folder is refused unless ``overwrite`` (then files
    of the same names are replaced, atomically, and other files are left alone). An unwritable place fails at
    once with a one-line error, before any work."""
    import datetime as dt

    if out is None:
        stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        p = Path(root) / f"{default_prefix}-{stamp}"
        k = 1
        while p.exists():
            k += 1
            p = Path(root) / f"{default_prefix}-{stamp}-{k}"
    else:
        p = Path(out)
    if p.exists() and not p.is_dir():
        raise OutputError(f"--out {p}: a file of that name is in the way; pass a folder")
    if p.is_dir() and any(p.iterdir()) and not overwrite:
        raise FileExistsError(f"{p} exists and is not empty: pass another --out, or --overwrite to replace the "
                              "files this command writes there")
    # writable? Checked on the nearest existing folder, without creating anything (a command that then fails
    # leaves no empty folder behind; the writers create the folder with their first file)
    probe_dir = p
    while not probe_dir.exists() and probe_dir != probe_dir.parent:
        probe_dir = probe_dir.parent
    if not probe_dir.is_dir() or not os.access(probe_dir, os.W_OK | os.X_OK):
        raise OutputError(f"--out {p}: cannot write there ({probe_dir} is not a writable folder); pass a writable "
                          "folder")
    return p
