"""docs/search.md's *Adding a method*, run as written: the example module registers a method that then
runs, stores its options and resumes through the runner and the command line, refuses bad options in
one line, and loads through the ``glso.methods`` entry-point group."""

from __future__ import annotations

import importlib.metadata
import re
import sys
from pathlib import Path

import pytest

from glso.cli import main
from glso.records.store import Store
from glso.search import registry
from glso.search.runner import RunConfig, Runner

DOC = Path(__file__).resolve().parents[2] / "docs" / "search.md"


def example_source() -> str:
    """The Python block of the page's *Adding a method* section."""
    section = DOC.read_text().split("### Adding a method", 1)[1].split("\n## ", 1)[0]
    (block,) = re.findall(r"```python\n(.*?)```", section, re.S)
    return block


@pytest.fixture
def example(tmp_path, monkeypatch):
    """The example as a module of its own (``longest_of``), registered; unregistered afterwards."""
    (tmp_path / "longest_of.py").write_text(example_source())
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("longest_of")
    yield module
    registry._METHODS.pop("longest-of", None)
    sys.modules.pop("longest_of", None)


def test_the_example_runs_stores_its_options_and_resumes(tmp_path, example, grammar):
    assert registry.get_method("longest-of") is example.SPEC
    assert "longest-of" in registry.method_names()
    config = RunConfig("longest-of", "flat", 3, seed=1, fidelity="smoke", options={"tries": 8}, threads=1)
    with Store(tmp_path / "r.sqlite") as store:
        first = Runner(store, config, grammar=grammar).run(max_new=1)
        assert first.status == "running" and len(first.records) == 1
        result = Runner(store, config, grammar=grammar).run()  # resumed after its first record
        run = result.run
    assert result.status == "done" and result.resumed_from == 1 and result.n_counted == 3
    assert run.options == {"tries": 8} and run.resolved_options == {"tries": 8, "max_depth": 20}
    assert run.label.endswith("-opts") and run.invalid_policy == "reject" and not run.counts_invalid
    assert all(len(r.rules) <= 20 for r in result.records)
    with Store(tmp_path / "again.sqlite") as store:  # the same seed proposes the same designs
        again = Runner(store, config, grammar=grammar).run()
    assert [r.design_hash for r in again.records] == [r.design_hash for r in result.records]


def test_the_example_refuses_bad_options_in_one_line(example, grammar):
    with pytest.raises(Exception, match=r"^option 'longest-of.tries': must be an integer >= 1, got 0$"):
        Runner(None, RunConfig("longest-of", "flat", 3, options={"tries": 0}), grammar=grammar)
    with pytest.raises(Exception, match=r"^option 'longest-of.depth': no such option \(longest-of's"):
        Runner(None, RunConfig("longest-of", "flat", 3, options={"depth": 9}), grammar=grammar)


def test_the_example_runs_from_the_command_line(tmp_path, capsys, example):
    db = tmp_path / "c.sqlite"
    argv = ["optimize", "--method", "longest-of", "--task", "flat", "--budget", "2", "--set", "tries=2"]
    main([*argv, "--fidelity", "smoke", "--threads", "1", "--no-video", "--db", str(db)])
    assert "done: 2/2 evaluations" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main([*argv[:-1], "tries=-3", "--fidelity", "smoke", "--db", str(tmp_path / "bad.sqlite")])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and err == "error: option 'longest-of.tries': must be an integer >= 1, got -3"
    assert not (tmp_path / "bad.sqlite").exists()


def test_a_package_registers_the_example_through_its_entry_point(tmp_path, monkeypatch):
    (tmp_path / "longest_of.py").write_text(example_source().replace("SPEC = register_method(", "SPEC = ("))
    monkeypatch.syspath_prepend(str(tmp_path))
    point = importlib.metadata.EntryPoint("longest-of", "longest_of:SPEC", registry.ENTRY_POINT_GROUP)

    def entry_points(group=None, **kwargs):
        return [point] if group == registry.ENTRY_POINT_GROUP else []

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
    monkeypatch.setattr(registry._PLUGINS, "loaded", False)
    try:
        assert "longest-of" not in registry._METHODS
        spec = registry.get_method("longest-of")  # the first lookup loads the entry points
        assert spec.options.defaults() == {"tries": 4, "max_depth": 20}
    finally:
        registry._METHODS.pop("longest-of", None)
        sys.modules.pop("longest_of", None)


def test_a_built_in_name_cannot_be_taken(example):
    from dataclasses import replace

    with pytest.raises(Exception, match="'ga' is a built-in method's name"):
        registry.register_method(replace(example.SPEC, name="ga"))
    assert registry.get_method("ga").options.method == "ga"
