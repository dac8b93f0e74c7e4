"""Derivations: rule sequences applied from the start graph, and random derivation.

A rule sequence identifies a design: every rule is applied at its first applicable match, as in all of
RoboGrammar's and GLSO's search code.
"""

from __future__ import annotations

import os
import random
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from glso.errors import DerivationError
from glso.grammar.grammar import Grammar
from glso.grammar.graph import Graph
from glso.grammar.rewrite import Match, TargetIndex, apply_rule, first_applicable_match, rule_set
from glso.grammar.walk import compact_walker

if TYPE_CHECKING:
    from glso.grammar.walk_jit import CompiledWalker

#: RoboGrammar's and GLSO's maximum rule-sequence length (``-d 40``).
MAX_DEPTH = 40


@dataclass(frozen=True, slots=True)
class Derivation:
    """A rule sequence and the graph it derives."""

    rules: tuple[int, ...]
    graph: Graph


def apply_step(grammar: Grammar, graph: Graph, rule_index: int) -> Graph | None:
    """Apply rule ``rule_index`` at its first applicable match; None if it has none."""
    rule = grammar.rules[rule_index]
    match = first_applicable_match(rule, graph)
    if match is None:
        return None
    return apply_rule(rule, graph, match)


def derive(grammar: Grammar, rules: Sequence[int], start: Graph | None = None) -> Graph:
    """Apply a rule sequence from the start graph. Raises DerivationError naming a bad step."""
    graph = grammar.start_graph() if start is None else start
    for step, rule_index in enumerate(rules):
        if not 0 <= rule_index < len(grammar.rules):
            raise DerivationError(
                f"step {step}: rule index {rule_index} is out of range "
                f"(the grammar has rules 0..{len(grammar.rules) - 1})"
            )
        result = apply_step(grammar, graph, rule_index)
        if result is None:
            raise DerivationError(
                f"step {step}: rule {rule_index} ({grammar.rules[rule_index].name}) has no applicable match"
            )
        graph = result
    return graph


def available(grammar: Grammar, graph: Graph) -> list[tuple[int, Graph]]:
    """Every applicable rule with the graph it yields (rule order)."""
    index = TargetIndex(graph)
    out = []
    for i, rule in enumerate(grammar.rules):
        match = first_applicable_match(rule, graph, index)
        if match is not None:
            out.append((i, apply_rule(rule, graph, match)))
    return out


def random_walk(grammar: Grammar, rng: random.Random, max_depth: int = MAX_DEPTH) -> Derivation:
    """One random derivation attempt: pick uniformly among applicable rules, apply at the first
    match; stop when the graph is terminal, no rule applies, or ``max_depth`` rules were applied.
    The result may be non-terminal.

    Runs on the compact state of ``glso.grammar.walk`` when the grammar's rule patterns allow it
    (RoboGrammar's do), else ``random_walk_reference``; both give the same derivation and draw the
    same random numbers."""
    walker = compact_walker(grammar)
    if walker is None:
        return random_walk_reference(grammar, rng, max_depth)
    rules, graph = walker.walk(rng, max_depth)
    return Derivation(rules, graph)


#: Set to ``0`` to keep ``compiled_walker`` off (the Python walk; the same walks, more slowly).
JIT_ENV = "GLSO_JIT"

_compiled: dict[tuple, tuple[Grammar, CompiledWalker | None]] = {}


def compiled_walker(grammar: Grammar) -> CompiledWalker | None:
    """The numba-compiled walk of ``grammar`` (``glso.grammar.walk_jit``), built once per process and
    grammar; None when the compact walk does not cover the grammar, when ``GLSO_JIT=0``, or when numba
    is missing or fails (a warning says why; the Python walk gives the same walks)."""
    key = (grammar.start_label, *(id(rule) for rule in grammar.rules))
    entry = _compiled.get(key)
    if entry is None:
        walker = compact_walker(grammar)
        compiled = None
        if walker is not None and os.environ.get(JIT_ENV, "1") != "0":
            try:
                # numba: slow to load (~1 s), needed by collections only
                from glso.grammar.walk_jit import build_compiled_walker

                compiled = build_compiled_walker(walker)
            except ModuleNotFoundError as exc:
                if exc.name not in ("numba", "llvmlite"):
                    raise
            except Exception as exc:  # numba's own failures: the Python walk is exact too
                message = f"the compiled walk is off ({type(exc).__name__}: {exc})"
                warnings.warn(message, RuntimeWarning, stacklevel=2)
        entry = _compiled[key] = (grammar, compiled)
    return entry[1]


def random_walk_reference(grammar: Grammar, rng: random.Random, max_depth: int = MAX_DEPTH) -> Derivation:
    """``random_walk`` on ``Graph`` objects through the general matcher (``glso.grammar.rewrite``):
    the reference that the compact walk (``glso.grammar.walk``) is tested against, and the walk of
    grammars it does not cover."""
    graph = grammar.start_graph()
    rules: list[int] = []
    compiled = rule_set(grammar.rules)
    while len(rules) < max_depth and not graph.is_terminal():
        index = TargetIndex(graph)
        options = compiled.first_applicable_nodes(index)
        if not options:
            break
        i, nodes = options[rng.randrange(len(options))]
        match = Match(nodes, compiled.patterns[i].edge_mapping(nodes, index))
        graph = apply_rule(grammar.rules[i], graph, match)
        rules.append(i)
    return Derivation(tuple(rules), graph)


def random_derivation(
    grammar: Grammar,
    rng: random.Random,
    max_depth: int = MAX_DEPTH,
    max_tries: int = 100_000,
) -> Derivation:
    """A random terminal design: random walks, restarted from scratch until one ends terminal."""
    for _ in range(max_tries):
        derivation = random_walk(grammar, rng, max_depth)
        if derivation.graph.is_terminal():
            return derivation
    raise DerivationError(f"no terminal design in {max_tries} random derivations of depth <= {max_depth}")
