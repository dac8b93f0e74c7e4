"""``glso methods list|show``: every registered method and its declared options, from the registry."""

from __future__ import annotations

import json

import pytest

from glso.cli import main
from glso.search.registry import get_method, method_names


def out(capsys, *argv) -> str:
    main(list(argv))
    return capsys.readouterr().out


def test_list_names_every_method(capsys):
    lines = out(capsys, "methods", "list").splitlines()
    assert [line.split()[0] for line in lines] == method_names()
    listed = json.loads(out(capsys, "methods", "list", "--json"))
    assert [m["name"] for m in listed] == method_names() and all(m["builtin"] for m in listed[:7])


@pytest.mark.parametrize("method", ["glso", "glso-turbo", "random", "mcts", "ghs", "ga", "latent-random"])
def test_show_gives_each_option_its_default_and_constraint(capsys, method):
    info = json.loads(out(capsys, "methods", "show", method, "--json"))
    spec = get_method(method)
    assert {o["name"]: o["default"] for o in info["options"]} == spec.defaults
    assert info["invalid_policy"] == spec.invalid_policy and info["uses_model"] == spec.uses_model
    text = out(capsys, "methods", "show", method)
    for o in info["options"]:
        assert any(line.split()[:2] == [o["name"], json.dumps(o["default"])] for line in text.splitlines())
        assert o["constraint"] in text


def test_show_marks_the_options_stored_runs_predate(capsys):
    text = out(capsys, "methods", "show", "glso")
    (line,) = [line for line in text.splitlines() if line.split()[:1] == ["gp_warm"]]
    assert "an integer >= 0" in line and "(a run stored before this option: 0)" in line


def test_an_unknown_method_is_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["methods", "show", "turbo"])
    err = capsys.readouterr().err
    assert (
        exc.value.code == 2
        and err.startswith("error: unknown search method 'turbo'")
        and err.count("\n") == 1
    )
