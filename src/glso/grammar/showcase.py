"""RoboGrammar's showcase designs: the four rule sequences its README lists, one per terrain it was found for.

They are the published reference points of the design space (Zhao et al., SIGGRAPH Asia 2020): the
designs RoboGrammar's own search found on ``flat``, ``ridged``, ``frozen`` and ``gap``. The sequences
index the rules of RoboGrammar's ``grammar_apr30``, which glso's default grammar reproduces rule for
rule (``glso.grammar.loader``), so they derive the same designs in it. glso uses them to anchor its
simulator (``docs/simulation.md``) and as the four designs a trained VAE must reconstruct
(``glso.model.metrics.showcase_reconstruction``).
"""

from __future__ import annotations

from glso.errors import GlsoError
from glso.grammar.derive import derive
from glso.grammar.grammar import Grammar
from glso.grammar.graph import Graph
from glso.grammar.loader import default_grammar

__all__ = ["SHOWCASE", "showcase_graph"]

SHOWCASE: dict[str, tuple[int, ...]] = {
    "flat": (0, 12, 7, 1, 12, 3, 10, 1, 3, 1, 12, 12, 1, 3, 10, 2, 16, 8, 1, 3, 12, 4, 1, 3, 2, 12, 18, 9, 18,
             8, 5, 5, 1, 12, 6, 3),
    "ridged": (0, 7, 1, 13, 1, 2, 16, 12, 13, 6, 4, 19, 4, 17, 5, 3, 2, 16, 4, 5, 18, 9, 8, 9, 9, 8),
    "frozen": (0, 1, 1, 1, 6, 7, 10, 11, 13, 2, 4, 3, 4, 16, 8, 14, 4, 8, 3, 15, 15, 5, 3, 9, 8),
    "gap": (0, 1, 1, 7, 1, 6, 10, 3, 2, 4, 10, 10, 3, 16, 4, 16, 18, 2, 5, 16, 8, 4, 8, 8, 18, 4, 5, 15, 9,
            8, 8),
}  # fmt: skip
"""Rule sequences (indices into the default grammar's rules) of the showcase design of each terrain."""


def showcase_graph(name: str, grammar: Grammar | None = None) -> Graph:
    """The showcase design ``name`` (a key of ``SHOWCASE``) derived in ``grammar`` (default: the
    shipped grammar, for which the sequences are written)."""
    if name not in SHOWCASE:
        raise GlsoError(f"showcase design {name!r}: expected one of {', '.join(SHOWCASE)}", field="name")
    return derive(default_grammar() if grammar is None else grammar, SHOWCASE[name])
