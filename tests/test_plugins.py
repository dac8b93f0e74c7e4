"""glso.plugins: an entry-point group is looked up on its first load only, at call time."""

from __future__ import annotations

import importlib.metadata

import pytest

from glso.plugins import EntryPointGroup


class Entry:
    def __init__(self, target):
        self.target = target

    def load(self):
        return self.target


def test_a_group_registers_objects_and_what_callables_return_once(monkeypatch):
    asked: list[str] = []
    entries = [Entry("plain"), Entry(lambda: "made"), Entry(lambda: None), Entry(3)]

    def entry_points(group):
        asked.append(group)
        return entries if group == "glso.things" else []

    registered: list[str] = []
    group = EntryPointGroup("glso.things", str, registered.append)
    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)  # after the group exists
    assert asked == [] and not group.loaded  # nothing is looked up before the first load
    group.load()
    group.load()
    assert asked == ["glso.things"] and registered == ["plain", "made"]  # None and 3 are not str


def test_a_failing_plug_in_is_not_hidden(monkeypatch):
    def broken():
        raise RuntimeError("plug-in broke")

    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group: [Entry(broken)])
    with pytest.raises(RuntimeError, match="plug-in broke"):
        EntryPointGroup("glso.things", str, print).load()
