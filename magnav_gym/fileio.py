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


def read_text_file(path: str | os.PathLike, max_bytes: int, *, too_big: str, not_text: str,
                   error: type[Exception] = UserInputError) -> str:
    """A file from someone else as UTF-8 text, checked before it is decoded: at most ``max_bytes`` (else
    ``error`` "<path>: N bytes, more than the <max_bytes> <too_big>"), and UTF-8 (else "<path>: not UTF-8 text
    (a UTF-16 file | byte k); <not_text>")."""
    p = Path(path)
    size = p.stat().st_size
    if size > max_bytes:
        raise error(f"{p}: {size} bytes, more than the {max_bytes} {too_big}")
    raw = p.read_bytes()
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        what = "a UTF-16 file" if raw[:2] in (b"\xff\xfe", b"\xfe\xff") else f"byte {exc.start}"
        raise error(f"{p}: not UTF-8 text ({what}); {not_text}") from None


def atomic_write(path: str | os.PathLike, write: Callable[[io.BufferedWriter], None]) -> Path:
    """Call ``write(fh)`` on a temporary file beside ``path``, then rename it to ``path``."""
    p = Path(path)
    q = p.parent
    while not q.exists() and q != q.parent:
        q = q.parent
    if not q.is_dir():  # mkdir would say only "File exists"
        raise OutputError(f"{p}: {q} is a file, not a folder, so {p.name} cannot be written under it; pass a path in "
                          "a folder")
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
    """An output folder cannot be used (not writable, a file in the way, foreign or mismatched results)."""


class OutputExistsError(OutputError, FileExistsError):
    """The output folder holds results that this command must not overwrite."""


class OutputMissingError(OutputError, FileNotFoundError):
    """``--resume`` names a folder that does not exist or holds nothing to resume."""


# The record every command writes first into the folder it creates: which command made it, with which
# settings, by which code. ``--resume`` checks it; a folder that holds only it is a claim with no results.
MARKER = ".magnav-output.json"
_claimed: dict[Path, dict] = {}  # folders claimed inside discard_unused_outputs: resolved path -> claim
_scopes: list[set[Path]] = []


def read_output_record(path: str | os.PathLike) -> dict | None:
    """The record of the command that made ``path`` (None: none, or unreadable)."""
    import json

    try:
        rec = json.loads((Path(path) / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) else None


def _plain(obj):
    import json

    return json.loads(json.dumps(obj, sort_keys=True, default=str))


def _flags_hint(offers: tuple[str, ...], resume: bool) -> str:
    ways = ["another --out"]
    if "--resume" in offers and not resume:
        ways.append("--resume to continue it")
    if "--overwrite" in offers:
        ways.append("--overwrite to replace the files this command writes there")
    return ", ".join(ways[:-1]) + (", or " if len(ways) > 1 else "") + ways[-1]


def check_resumable(path: str | os.PathLike, command: str, settings: dict | None = None) -> dict:
    """The folder's record, if it is a folder of ``command`` made with ``settings`` by this code; otherwise an
    ``OutputError`` that names the difference."""
    from . import code_version

    p = Path(path)
    rec = read_output_record(p)
    if rec is None:
        raise OutputError(f"--resume: {p} has no readable {MARKER}: it was not made by `magnav {command}` (or by a "
                          "version that did not record its settings); pass the --out of the run to continue, or "
                          "start a new run without --resume")
    if rec.get("command") != command:
        raise OutputError(f"--resume: {p} holds the results of `magnav {rec.get('command')}`, not `magnav {command}`; "
                          f"pass the --out of a {command} run, or start a new run with another --out")
    want, got = _plain(settings or {}), rec.get("settings") or {}
    diff = [f"{k} = {got.get(k)!r} there, {want.get(k)!r} now" for k in sorted(set(want) | set(got))
            if got.get(k) != want.get(k)]
    if diff:
        raise OutputError(f"--resume: {p} was made with other settings ({'; '.join(diff)}): resume it with its "
                          "settings, or start a new run with another --out")
    if rec.get("code") != code_version():
        raise OutputError(f"--resume: {p} was made by code {rec.get('code')}, this is {code_version()}: its results "
                          "would not be reused; start a new run with another --out")
    return rec


def _write_marker(p: Path, command: str, settings: dict | None, exclusive: bool) -> dict:
    import datetime as dt
    import json

    from . import code_version

    rec = {"command": command, "settings": _plain(settings or {}), "code": code_version(),
           "created": dt.datetime.now().isoformat(timespec="seconds"), "pid": os.getpid()}
    text = json.dumps(rec, indent=2) + "\n"
    if exclusive:  # two processes racing for one empty folder: one wins, the other sees a non-empty folder
        fd = os.open(p / MARKER, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
    else:
        atomic_write_text(p / MARKER, text)
    return rec


def record_output(path: str | os.PathLike, command: str, settings: dict | None = None) -> dict:
    """Write the output record into an existing folder that has none (a folder of an earlier version)."""
    return _write_marker(Path(path), command, settings, exclusive=True)


def output_dir(out: str | os.PathLike | None, default_prefix: str, overwrite: bool = False,
               root: str = "results", *, command: str | None = None, settings: dict | None = None,
               resume: bool = False, offers: tuple[str, ...] = ("--overwrite",)) -> Path:
    """The folder a command writes into, claimed before any work is done (the one output rule).

    ``out=None``: a new folder ``<root>/<default_prefix>-<YYYYmmdd-HHMMSS>[-k]``, created with an exclusive
    ``os.mkdir``, so runs started in the same second (by other processes too) get folders of their own.
    ``out`` given: created if missing; an existing empty folder is claimed; a non-empty one is refused unless
    ``overwrite`` (files of the same names are then replaced, atomically, and other files left alone) or
    ``resume`` and it is a folder of the same ``command`` with the same ``settings`` made by this code
    (``check_resumable``). The claim is ``MARKER`` (command, settings, code version), written first.

    ``offers``: the flags the calling command has (``--overwrite``, ``--resume``), so that an error advises
    only those. A folder this process already claimed for the same command is returned as is. An unwritable
    place fails at once with a one-line error. Wrap a command in ``discard_unused_outputs()`` so that a
    command that fails before writing anything leaves no folder behind."""
    command = command or default_prefix
    if out is None and not resume:
        base = Path(root)
        stamp = _stamp()
        _check_writable(base, base)
        parents = _mkdirs(base)
        for k in range(1, 10_000):
            p = base / (f"{default_prefix}-{stamp}" + (f"-{k}" if k > 1 else ""))
            try:
                _mkdir(p)
            except FileExistsError:
                continue
            return _claim(p, command, settings, created=True, parents=parents)
        raise OutputError(f"{base}: no free folder name for {default_prefix}-{stamp}; pass --out")
    if out is None:
        raise OutputMissingError("--resume needs the --out folder of the run to continue")
    p = Path(out)
    known = _claimed.get(p.resolve())
    if known is not None and known["record"]["command"] == command:
        return p
    if p.exists() and not p.is_dir():
        raise OutputError(f"--out {p}: a file of that name is in the way; pass a folder")
    if resume:
        if not p.is_dir():
            raise OutputMissingError(f"--resume: no folder {p} to resume; run without --resume first")
        _register(p, {"created": False, "record": check_resumable(p, command, settings), "resumed": True})
        return p
    _check_writable(p, p)
    created, parents = False, []
    if not p.exists():
        parents = _mkdirs(p.parent)
        try:
            _mkdir(p)
            created = True
        except FileExistsError:
            pass
    if any(p.iterdir()):
        if not overwrite:
            raise OutputExistsError(f"{p} exists and is not empty: pass {_flags_hint(offers, resume)}")
        return _claim(p, command, settings, created=False, overwrote=True)
    try:
        return _claim(p, command, settings, created=created, parents=parents)
    except FileExistsError:  # another process claimed it between our look and our claim
        raise OutputExistsError(f"{p} was just claimed by another run: pass {_flags_hint(offers, resume)}") from None


def _stamp() -> str:
    import datetime as dt

    return dt.datetime.now().strftime("%Y%m%d-%H%M%S")


def _check_writable(p: Path, shown: Path) -> None:
    # checked on the nearest existing folder, before anything is created
    probe_dir = p
    while not probe_dir.exists() and probe_dir != probe_dir.parent:
        probe_dir = probe_dir.parent
    if probe_dir.exists() and not probe_dir.is_dir():  # a file where a folder of the path should be
        raise OutputError(f"--out {shown}: {probe_dir} is a file, not a folder, so nothing can be created under "
                          "it; pass a folder path")
    if not probe_dir.is_dir() or not os.access(probe_dir, os.W_OK | os.X_OK):
        raise OutputError(f"--out {shown}: cannot write there ({probe_dir} is not a writable folder); pass a "
                          "writable folder")


def _mkdirs(p: Path) -> list[Path]:
    """``p`` and its missing parents created; the ones this call created, innermost first."""
    made = []
    q = p
    while not q.exists() and q != q.parent:
        made.append(q)
        q = q.parent
    for d in reversed(made):
        try:
            _mkdir(d)
        except FileExistsError:
            made.remove(d)
    return made


def _mkdir(d: Path) -> None:
    try:
        os.mkdir(d)
    except FileExistsError:
        raise
    except OSError as exc:  # e.g. a read-only or virtual file system that os.access does not see
        raise OutputError(f"--out {d}: cannot create it ({exc.strerror or exc}); pass a writable folder") from None


def _claim(p: Path, command: str, settings: dict | None, created: bool, parents: list | None = None,
           overwrote: bool = False) -> Path:
    rec = _write_marker(p, command, settings, exclusive=not overwrote)
    _register(p, {"created": created, "record": rec, "parents": [d.resolve() for d in parents or []],
                  "overwrote": overwrote})
    return p


def _register(p: Path, info: dict) -> None:
    if _scopes:  # only inside discard_unused_outputs (outside it there is no end to forget the claim at)
        _claimed[p.resolve()] = info
        _scopes[-1].add(p.resolve())


def _release(paths) -> None:
    # the claims among ``paths`` that hold nothing but their record (a command that failed before writing a
    # result): the record is removed, and the folder too if this process created it
    for path in paths:
        info = _claimed.pop(path, None)
        if info is None or info.get("resumed") or info.get("overwrote"):
            continue
        try:
            if [c.name for c in path.iterdir()] != [MARKER]:
                continue
            rec = read_output_record(path)
            if rec is None or rec.get("pid") != os.getpid() or rec.get("created") != info["record"]["created"]:
                continue
            (path / MARKER).unlink()
            if info["created"]:
                path.rmdir()
                for d in info.get("parents", []):  # the folders made to hold it, if still empty
                    if any(d.iterdir()):
                        break
                    d.rmdir()
        except OSError:
            pass


class discard_unused_outputs:
    """Context manager (and decorator) around a command: a folder claimed inside it by ``output_dir`` is
    released on an exception if it holds nothing but the claim (nothing written, nothing left behind); on
    leaving, its claims are forgotten (a later ``output_dir`` of the same folder is checked again). Inside,
    ``output_dir`` returns a folder already claimed for the same command as is (a command's entry point and
    the function it calls may both ask for it)."""

    def __enter__(self):
        _scopes.append(set())
        return self

    def __exit__(self, exc_type, exc, tb):
        mine = _scopes.pop()
        if exc_type is not None:
            _release(mine)
        for path in mine:
            _claimed.pop(path, None)
        return False

    def __call__(self, fn):
        import functools

        @functools.wraps(fn)
        def wrapped(*a, **kw):
            with discard_unused_outputs():
                return fn(*a, **kw)

        return wrapped
