"""Registers ``glso/Locomotion-v0`` with Gymnasium once both ``glso`` and ``gymnasium`` are imported.

``import glso`` must stay cheap (the command line imports it, and Gymnasium pulls in numpy), so it
does not import Gymnasium. If Gymnasium is already imported, ``install()`` registers at once;
otherwise it puts a finder on ``sys.meta_path`` that registers right after Gymnasium's own import
has run, and then removes itself. Either way ``gymnasium.make("glso/Locomotion-v0", ...)`` works after
``import glso``, in whichever order the two are imported. Registering names only the entry point
(``glso.control.gym_env:LocomotionEnv``): the simulator is loaded by ``make``.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
from types import ModuleType
from typing import Any

ENV_ID = "glso/Locomotion-v0"
ENTRY_POINT = "glso.control.gym_env:LocomotionEnv"


def register(gymnasium: ModuleType) -> None:
    """Register the environment with ``gymnasium`` (once)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT, disable_env_checker=False)


class _RegisteringLoader(importlib.abc.Loader):
    """Gymnasium's own loader, with ``register`` run after the module has executed."""

    def __init__(self, loader: Any) -> None:
        self._loader = loader

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        return self._loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self._loader.exec_module(module)
        register(module)

    def __getattr__(self, name: str) -> Any:  # resources, source and so on: the real loader's
        return getattr(self._loader, name)


class _GymnasiumFinder(importlib.abc.MetaPathFinder):
    """Finds ``gymnasium`` with the other finders and wraps its loader; removes itself on use."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if fullname != "gymnasium":
            return None
        uninstall()
        for finder in sys.meta_path:
            find = getattr(finder, "find_spec", None)
            spec = find(fullname, path, target) if find is not None else None
            if spec is not None:
                break
        else:
            return None  # not installed: the import fails as it would have
        if spec.loader is not None:
            spec.loader = _RegisteringLoader(spec.loader)
        return spec


def install() -> None:
    """Register now if Gymnasium is imported, else as soon as it is."""
    module = sys.modules.get("gymnasium")
    if module is not None and hasattr(module, "register"):
        register(module)
    elif not any(isinstance(f, _GymnasiumFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _GymnasiumFinder())


def uninstall() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _GymnasiumFinder)]


__all__ = ["ENTRY_POINT", "ENV_ID", "install", "register", "uninstall"]
