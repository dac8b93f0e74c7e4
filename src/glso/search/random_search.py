"""Random search: random grammar derivations (RoboGrammar's ``RandomSearch``, ``design_search.py``).

Each candidate is a fresh random derivation: from the start graph, pick a rule uniformly among the
applicable ones, apply it at its first match, until the graph is terminal (restarting a walk that
dead-ends or exceeds ``max_depth`` rules). Invalid designs (self-colliding at rest, or a
simulation that blows up) are resampled without using budget, as in RoboGrammar; the runner does that
because this method is registered with ``counts_invalid=False``.
"""

from __future__ import annotations

from glso.grammar.derive import random_derivation

from .base import Candidate, SearchContext, Searcher
from .methods import RandomOptions


class RandomSearch(Searcher):
    """Uniform random derivations; the candidate at step k depends only on (seed, k)."""

    def __init__(self, context: SearchContext) -> None:
        super().__init__(context)
        self.max_depth = RandomOptions.from_dict(context.options).max_depth

    def ask(self) -> Candidate:
        derivation = random_derivation(
            self.context.grammar, self.context.pyrandom(self.n_asked), self.max_depth
        )
        return Candidate(derivation.graph, rules=derivation.rules)


def make_searcher(context: SearchContext) -> RandomSearch:
    return RandomSearch(context)


__all__ = ["RandomSearch", "make_searcher"]
