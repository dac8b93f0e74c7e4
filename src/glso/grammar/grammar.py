"""A grammar: an ordered list of rules plus the start graph's label.

Rule indices are positions in ``rules``; a rule sequence (list of indices, each applied at its first
applicable match) therefore identifies a design for a given grammar. ``content_hash`` identifies the
grammar's semantics (rules, attributes, order), independent of the file format it was read from.
"""

from __future__ import annotations

import contextlib
import gc
import hashlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from glso.errors import GrammarError
from glso.grammar.graph import Graph, Node, NodeAttrs
from glso.grammar.rules import Rule


@dataclass(frozen=True)
class Grammar:
    name: str
    rules: tuple[Rule, ...]
    start_label: str = "robot"
    source: str = ""  # where it was read from (a path, or "default")
    _hash: list[str] = field(default_factory=list, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.rules)

    def start_graph(self) -> Graph:
        """One nonterminal node named after the start label (RoboGrammar: ``robot``)."""
        return Graph([Node(self.start_label, NodeAttrs(label=self.start_label))], [], "")

    def rule_index(self, name: str) -> int:
        for i, rule in enumerate(self.rules):
            if rule.name == name:
                return i
        raise KeyError(name)

    @property
    def content_hash(self) -> str:
        """SHA-256 (hex, first 16 digits) over the start label and every rule's graphs, in order."""
        if not self._hash:
            h = hashlib.sha256()
            h.update(f"start={self.start_label}\n".encode())
            for rule in self.rules:
                h.update(_rule_text(rule).encode())
            self._hash.append(h.hexdigest()[:16])
        return self._hash[0]


def _rule_text(rule: Rule) -> str:
    lines = [f"rule {rule.name}"]
    for side, graph in (("L", rule.lhs), ("R", rule.rhs)):
        for node in graph.nodes:
            lines.append(f"{side} node {node.name} {node.attrs!r}")
        for edge in graph.edges:
            lines.append(f"{side} edge {edge.tail}->{edge.head} {edge.attrs!r}")
    lines.append(f"common {rule.common_nodes!r} {rule.common_edges!r}")
    return "\n".join(lines) + "\n"


def read_grammar_text(path: str | Path) -> str:
    """The text of a grammar file, with one-line errors for missing or unreadable files."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise GrammarError(f"{path}: no such file") from None
    except UnicodeDecodeError as exc:
        raise GrammarError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    except OSError as exc:
        raise GrammarError(f"{path}: cannot read ({exc.strerror or exc})") from None


@contextlib.contextmanager
def collection_paused() -> Iterator[None]:
    """Pause Python's cyclic garbage collector while a reader builds a grammar, then restore it.

    A reader makes many small objects (tokens, attribute sets, nodes) and none of them form cycles,
    so collections during a read find nothing: they only scan the objects made so far, again and
    again as the read goes on (a third of a large ``.dot`` file's read time, more the larger the
    file). Paused, the tokens are freed unscanned and the grammar's objects are scanned by the
    collections after the read, as any new objects are. The collector stays off if it was off. (The
    switch is process-wide: reads in two threads at once may end each other's pause early, and the
    collector is on after both if it was on before.)"""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
