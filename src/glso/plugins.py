"""Entry points: how other packages add entries to one of glso's tables (search methods, tasks).

An ``EntryPointGroup`` is loaded once, on the first lookup that needs it and not at import:
``importlib.metadata`` is asked then, so that a package installed after glso was imported is found
and no plug-in is imported by a command that does not look anything up. An entry point names an
object of the table's kind, or a callable that returns one (or registers its objects itself and
returns anything else). Errors of a plug-in (a failing import, a refused name) propagate.
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class EntryPointGroup(Generic[T]):
    """The entry points of group ``name``, each giving a ``kind`` that ``register`` adds to a table."""

    def __init__(self, name: str, kind: type[T], register: Callable[[T], object]) -> None:
        self.name = name
        self.kind = kind
        self.register = register
        self.loaded = False

    def load(self) -> None:
        """Load and register the group's entry points (the first call only)."""
        if self.loaded:
            return
        self.loaded = True
        for entry in importlib.metadata.entry_points(group=self.name):
            target = entry.load()
            if callable(target) and not isinstance(target, self.kind):
                target = target()
            if isinstance(target, self.kind):
                self.register(target)


__all__ = ["EntryPointGroup"]
