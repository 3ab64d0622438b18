"""Registers the MagNav env ids in every Python process that imports gymnasium (spawned workers included).

Gymnasium 1.x has no plugin entry points, so ``gym.make("MagNav-v0")`` in a worker started with spawn or
forkserver (SB3's SubprocVecEnv default, torchrl's ParallelEnv, tianshou) would not find the id unless the
worker imported magnav_gym. The ``magnav_gym_autoregister.pth`` file that pip installs beside this module
imports it at interpreter start; it imports nothing else and only watches for the first import of
gymnasium, after which it calls ``magnav_gym.registration.register_envs()`` (cheap: no numba, no
physics). Set ``MAGNAV_GYM_NO_AUTOREGISTER=1`` to switch it off.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import os
import sys


class _Loader(importlib.abc.Loader):
    def __init__(self, inner, finder):
        self._inner = inner
        self._finder = finder

    def create_module(self, spec):
        return self._inner.create_module(spec)

    def exec_module(self, module):
        try:
            sys.meta_path.remove(self._finder)  # gymnasium is being imported: the hook's work ends here
        except ValueError:
            pass
        self._inner.exec_module(module)
        try:
            from magnav_gym.registration import register_envs

            register_envs()
        except Exception:  # noqa: BLE001 - never break an import of gymnasium
            pass

    def __getattr__(self, name):  # resource readers, is_package, ... of the real loader
        return getattr(self._inner, name)


class _Finder(importlib.abc.MetaPathFinder):
    """Wraps gymnasium's loader. It stays on ``sys.meta_path`` until gymnasium is actually executed: a mere
    ``importlib.util.find_spec("gymnasium")`` probe (torchrl makes one at import) returns a wrapped spec that is
    never executed, and the import that follows must still find the hook."""

    def __init__(self):
        self._busy = False

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "gymnasium" or self._busy:
            return None
        self._busy = True  # the lookup below asks every finder again, this one included
        try:
            spec = importlib.util.find_spec(fullname)
        finally:
            self._busy = False
        if spec is not None and spec.loader is not None and not isinstance(spec.loader, _Loader):
            spec.loader = _Loader(spec.loader, self)
        return spec


def install() -> None:
    if os.environ.get("MAGNAV_GYM_NO_AUTOREGISTER") or "gymnasium" in sys.modules:
        return
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())


install()
