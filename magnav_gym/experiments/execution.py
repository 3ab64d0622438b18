"""One execution layer for everything that fans out: Monte Carlo chunks, benchmark cells, sweeps, training
seeds. ``backend.map(fn, units)`` yields ``(unit, result)`` as units finish.

* ``LocalBackend`` (default, no extra dependency): runs the units one after the other in this process.
  The plant is already batched (a chunk of trials is one vectorised call), so a process pool would add
  little on a few cores.
* ``RayBackend``: each unit is a Ray task (``ray.remote``) on a running cluster (``address="auto"``,
  ``"ray://host:10001"`` or ``"host:port"``) or, with no address, a local Ray instance on this machine's
  CPUs. A task whose worker dies is retried by Ray (``max_retries``); the driver collects each unit's
  result exactly once, keyed by the unit.

Contract for unit functions (what makes both backends give the same numbers): a unit is a small picklable
description (a dict of plain data: task config, policy name or path, trial seeds); the function is a
top-level function of this package, pure, and returns plain arrays. Only the driver writes files, so
resume works the same on every backend. Per-trial results do not depend on how trials are cut into
units (tested), so a campaign on Ray equals the local one bit for bit.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from ..params import UserInputError

BACKENDS = ("local", "ray")


class LocalBackend:
    name = "local"

    def map(self, fn: Callable[[Any], Any], units: Iterable[Any]) -> Iterator[tuple[Any, Any]]:
        for u in units:
            yield u, fn(u)

    def shutdown(self) -> None:
        pass


class RayBackend:
    """Units as Ray tasks. ``num_cpus`` per task (1: one unit per CPU)."""

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None, max_retries: int = 3,
                 cpus_per_task: float = 1.0):
        try:
            import ray
        except ImportError:
            raise UserInputError("--backend ray needs Ray: pip install 'magnav-gym[ray]' (or pip install "
                                 "'ray[tune]'), on the driver and on every worker node") from None
        self._ray = ray
        self._owned = False
        if not ray.is_initialized():
            kw: dict[str, Any] = {"ignore_reinit_error": True, "include_dashboard": False, "log_to_driver": False,
                                  "configure_logging": False}
            if address:
                _check_reachable(address)
                kw["address"] = address
            elif num_cpus:
                kw["num_cpus"] = int(num_cpus)
            # workers must find the same package: pass this process's import path (a no-op when installed).
            # Ray runs one unit per CPU, so each worker's kernels run on one thread: numba's threaded plant
            # path in every worker would oversubscribe the cores (measured: Ray at 0.50x local on 2 CPUs)
            threads = str(max(1, int(cpus_per_task)))
            kw["runtime_env"] = {"env_vars": {"PYTHONPATH": os.pathsep.join(_package_path()),
                                              "NUMBA_NUM_THREADS": threads, "OMP_NUM_THREADS": threads}}
            try:
                ray.init(**kw)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise UserInputError(f"--backend ray: cannot reach a Ray cluster at {address!r} ({exc}); start one "
                                     "with `ray start --head` or drop --address for a local Ray instance") from None
            self._owned = True
        self.max_retries = int(max_retries)
        self.cpus_per_task = float(cpus_per_task)

    def map(self, fn: Callable[[Any], Any], units: Iterable[Any]) -> Iterator[tuple[Any, Any]]:
        ray = self._ray
        remote = ray.remote(num_cpus=self.cpus_per_task, max_retries=self.max_retries)(fn)
        pending = {}
        for u in units:
            pending[remote.remote(u)] = u
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                unit = pending.pop(ref)
                yield unit, ray.get(ref)

    def shutdown(self) -> None:
        if self._owned and self._ray.is_initialized():
            self._ray.shutdown()


CONNECT_TIMEOUT = 3.0  # s: a cluster's head answers at once; Ray itself retries for minutes before it says a word


def _check_reachable(address: str) -> None:
    """Fail within seconds, naming the address and the fix, if nothing listens at a ``host:port`` or
    ``ray://host:port`` address (``auto``, a running cluster on this machine, is left to Ray)."""
    import socket

    if address in ("auto", "local"):
        return
    target = address[len("ray://"):] if address.startswith("ray://") else address
    host, sep, port = target.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise UserInputError(f"--address {address!r}: use auto (a cluster started on this machine), host:port (its "
                             "head, e.g. 10.0.0.5:6379) or ray://host:port (Ray Client, e.g. ray://head-node:10001)")
    if not 0 < int(port) < 65536:
        raise UserInputError(f"--address {address!r}: port {port} is not a TCP port (1..65535)")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT):
            pass
    except OSError as exc:
        raise UserInputError(f"--backend ray: nothing answers at --address {address} ({exc.strerror or exc}); start "
                             "the cluster's head there (`ray start --head`), give its address (host:6379, or "
                             "ray://host:10001 for Ray Client), or drop --address for a local Ray instance") from None


def _package_path() -> list[str]:
    """The folder that holds ``magnav_gym`` (for workers of a local Ray instance started from a checkout)."""
    import magnav_gym

    here = os.path.dirname(os.path.dirname(os.path.abspath(magnav_gym.__file__)))
    return [here] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]


def progress_bar(total: int, desc: str, progress: bool):
    """A tqdm bar over ``total`` units when ``progress`` (and tqdm is installed), else None."""
    if not (progress and total):
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc=desc, leave=False, unit="unit")


def progress_map(backend, fn: Callable[[Any], Any], units: list, desc: str = "", progress: bool = False
                 ) -> Iterator[tuple[Any, Any]]:
    """``backend.map(fn, units)`` (None: this process) with a progress bar: ``(unit, result)`` as units finish."""
    bar = progress_bar(len(units), desc, progress)
    try:
        for item in (backend or LocalBackend()).map(fn, units):
            if bar is not None:
                bar.update(1)
            yield item
    finally:
        if bar is not None:
            bar.close()


def ordered_map(backend, fn: Callable[[Any], Any], units: list, desc: str = "", progress: bool = False) -> list:
    """The results of ``fn`` over ``units`` in the order of ``units``, whatever order they finish in.
    Units are plain data and ``fn`` is pure, so equal units (keyed by their JSON) have equal results; a
    unit that is not plain data fails here (no lossy fallback such as ``str`` that could merge two units)."""
    def key(u) -> str:
        return json.dumps(u, sort_keys=True)

    done = {key(u): r for u, r in progress_map(backend, fn, units, desc, progress)}
    return [done[key(u)] for u in units]


def make_backend(name: str = "local", address: str | None = None, num_cpus: int | None = None):
    if name not in BACKENDS:
        raise UserInputError(f"--backend {name!r}: one of {BACKENDS}")
    if name == "local":
        if address:
            raise UserInputError("--address needs --backend ray")
        return LocalBackend()
    return RayBackend(address=address, num_cpus=num_cpus)
