"""A results folder with atomic writes and checked reuse (for ``--resume``), shared by every experiment."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from .. import code_version
from ..fileio import atomic_write_text, save_npz


class ResultsDir:
    """The results folder: atomic writes, and checked reuse for --resume.

    Every data file carries ``_meta``: the stage, its settings and the code version
    (``magnav_gym.code_version``). ``load_valid`` returns a file's arrays only if it reads whole and its
    meta matches what the stage would compute now; otherwise (truncated, from another mode or setting, from
    other code, other seeds) it warns and returns None, and the stage recomputes it."""

    def __init__(self, path: Path):
        self.path = path
        path.mkdir(parents=True, exist_ok=True)

    def has(self, name: str) -> bool:
        return (self.path / name).is_file()

    def save_npz(self, name: str, meta: dict | None = None, **arrays) -> None:
        if meta is not None:
            arrays["_meta"] = np.array(json.dumps({**meta, "code": code_version()}, sort_keys=True))
        save_npz(self.path / name, **arrays)

    def load_npz(self, name: str) -> dict:
        with np.load(self.path / name, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}

    def load_valid(self, name: str, meta: dict, seeds=None) -> dict | None:
        if not self.has(name):
            return None
        import warnings

        why = None
        try:
            data = self.load_npz(name)
            got = json.loads(str(data.pop("_meta"))) if "_meta" in data else None
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:  # truncated or not an npz
            data, got, why = None, None, f"unreadable ({type(exc).__name__})"
        want = {**meta, "code": code_version()}
        if why is None and got != json.loads(json.dumps(want, sort_keys=True)):
            diff = sorted(k for k in set(want) | set(got or {}) if (got or {}).get(k) != want.get(k))
            why = f"made with other {', '.join(diff)}" if got else "has no provenance"
        if why is None and seeds is not None and not np.array_equal(data.get("seeds"), np.asarray(seeds)):
            why = "made for other trial seeds"
        if why is not None:
            warnings.warn(f"{self.path / name} {why}: recomputing it", stacklevel=3)
            return None
        return data

    def text(self, name: str, text: str) -> None:
        atomic_write_text(self.path / name, text)
