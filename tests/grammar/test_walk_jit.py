"""The compiled walk equals the Python walks: the same random stream (CPython's MT19937 and
``randrange``), the same walks, the same rejection counts, and the generator left in the same state.
"""

from __future__ import annotations

import random
import sys
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from glso.design.robot import link_count
from glso.grammar import derive
from glso.grammar.derive import compiled_walker, random_walk_reference
from glso.grammar.loader import load_grammar
from glso.grammar.walk import CompactWalker, compact_walker
from tests.grammar.test_walk import _grammars

walk_jit = pytest.importorskip("glso.grammar.walk_jit", exc_type=ImportError)


@pytest.fixture(scope="module")
def default():
    return load_grammar(None)


@pytest.fixture(scope="module")
def compiled(default):
    found = compiled_walker(default)
    assert found is not None
    return found


def _python_search(walk, rng: random.Random, max_depth: int, min_size: int, budget: int):
    """``CompiledWalker.search`` as a loop over one-walk calls: (rules, graph, nonterminal, too small,
    first rejection)."""
    nonterminal = too_small = 0
    first = None
    for _ in range(budget):
        rules, graph = walk(rng, max_depth)
        if not graph.is_terminal():
            nonterminal += 1
            first = first or "nonterminal"
        elif graph.nodes and link_count(graph, min_size) < min_size:
            too_small += 1
            first = first or "too_small"
        else:
            return rules, graph, nonterminal, too_small, first
    return None, None, nonterminal, too_small, first


def _check(compiled, walk, seed: int, searches: int, max_depth: int, min_size: int, budget: int) -> None:
    new_rng, ref_rng = random.Random(seed), random.Random(seed)
    for k in range(searches):
        got = compiled.search(new_rng, max_depth, min_size, budget)
        want = _python_search(walk, ref_rng, max_depth, min_size, budget)
        assert (got.rules, got.graph, got.nonterminal, got.too_small, got.first_rejection) == want, k
        assert new_rng.getstate() == ref_rng.getstate(), f"search {k}"


@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 2**32 - 1), draws=st.integers(1, 800))
@settings(max_examples=60, deadline=None)
def test_randbelow_is_cpythons_randrange(seed, n, draws):
    rng = random.Random(seed)
    _, internal, _ = rng.getstate()
    mt = np.array(internal[:624], np.int64)
    pos = np.array([internal[624]], np.int64)
    for bound in (n, 1, 2, 3, 2**31, 5):
        got = [walk_jit._randbelow(mt, pos, bound) for _ in range(draws)]
        assert got == [rng.randrange(bound) for _ in range(draws)]
        assert (*mt.tolist(), int(pos[0])) == rng.getstate()[1]


@given(seed=st.integers(0, 2**32 - 1), depth=st.sampled_from([0, 1, 5, 12, 40]), min_size=st.integers(1, 16))
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_search_equals_the_python_walks_on_robogrammars_grammar(compiled, default, seed, depth, min_size):
    walker = compact_walker(default)
    _check(compiled, walker.walk, seed, 6, depth, min_size, 1_000)


def test_search_equals_the_reference_walk_and_stops_at_its_budget(compiled, default):
    def reference(rng, max_depth):
        derivation = random_walk_reference(default, rng, max_depth)
        return derivation.rules, derivation.graph

    _check(compiled, reference, 3, 20, 40, 11, 10**6)
    _check(compiled, reference, 4, 20, 40, 11, 3)  # most searches run out of walks
    _check(compiled, reference, 5, 5, 40, 10**6, 50)  # none is large enough


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grammar=_grammars(), seed=st.integers(0, 2**16), depth=st.integers(0, 12), min_size=st.integers(1, 6))
def test_search_equals_the_reference_walk_on_random_grammars(grammar, seed, depth, min_size):
    found = walk_jit.build_compiled_walker(CompactWalker(grammar))
    assert found is not None

    def reference(rng, max_depth):
        derivation = random_walk_reference(grammar, rng, max_depth)
        return derivation.rules, derivation.graph

    _check(found, reference, seed, 4, depth, min_size, 30)


def test_glso_jit_0_turns_the_compiled_walk_off(default, monkeypatch):
    monkeypatch.setattr(derive, "_compiled", {})
    monkeypatch.setenv(derive.JIT_ENV, "0")
    assert compiled_walker(default) is None


def test_a_failing_numba_falls_back_with_a_warning(default, monkeypatch):
    def broken(walker):
        raise RuntimeError("no LLVM here")

    monkeypatch.setattr(derive, "_compiled", {})
    monkeypatch.setattr(walk_jit, "build_compiled_walker", broken)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert compiled_walker(default) is None
    assert any("compiled walk is off" in str(w.message) for w in caught)


def test_without_numba_the_python_walk_runs_silently(default, monkeypatch):
    monkeypatch.setattr(derive, "_compiled", {})
    monkeypatch.setitem(sys.modules, "numba", None)  # `import numba` fails as if it were not installed
    monkeypatch.delitem(sys.modules, "glso.grammar.walk_jit")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compiled_walker(default) is None
