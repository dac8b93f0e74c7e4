"""Tests of glso.grammar.grammar: the collector paused while a grammar is read."""

from __future__ import annotations

import gc

import pytest

from glso.errors import GrammarError
from glso.grammar.dot import parse_dot
from glso.grammar.grammar import collection_paused


def test_collection_paused_restores_the_collector_as_it_was():
    assert gc.isenabled()
    with collection_paused():
        assert not gc.isenabled()
    assert gc.isenabled()
    with pytest.raises(ValueError), collection_paused():
        raise ValueError
    assert gc.isenabled()
    gc.disable()
    try:
        with collection_paused():
            pass
        assert not gc.isenabled()  # off before, off after
    finally:
        gc.enable()


def test_readers_leave_the_collector_on_after_a_grammar_and_after_an_error():
    parse_dot("digraph r { subgraph L { a } subgraph R { a } }")
    assert gc.isenabled()
    with pytest.raises(GrammarError):
        parse_dot("digraph r { subgraph L { a [length=x] } }")
    assert gc.isenabled()
