"""The searcher interface and the records a run produces.

A *searcher* proposes designs one at a time (``ask``) and learns from their outcomes (``tell``). The
runner (``glso.search.runner``) owns everything else: evaluation, the repeat cache, budget accounting,
the results store and resuming.

Contract, so that a killed run resumes exactly:

* a searcher's state is a function of the records told to it, in order: ``restore(records)`` on a fresh
  searcher must leave it in the state it had after telling those records one by one (the default
  ``restore`` simply tells them again);
* all randomness used by ``ask`` comes from ``SearchContext.rng(step)`` / ``pyrandom(step)``, streams
  that depend only on the run seed and the step (the number of records told so far), never on a
  generator carried across steps.

A searcher that follows both continues, after a resume, the same sequence of candidates as an
uninterrupted run. Batch methods (a GA population) still hand out one candidate per ``ask`` and must
rebuild any pending batch from the told records.

A method is registered, with its options dataclass, in ``glso.search.registry``; the runner and the
command line look it up by name. ``SearchContext.options`` holds every option in force as a dict (what
the run stores); a searcher reads them through its options class (``GlsoOptions.from_dict``).
"""

from __future__ import annotations

import json
import random
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from glso.errors import GlsoError, SearchError

if TYPE_CHECKING:
    from glso.control.task import Task
    from glso.grammar.grammar import Grammar
    from glso.grammar.graph import Graph


@runtime_checkable
class LatentDecoder(Protocol):
    """Anything that turns a latent point into a design graph (a trained VAE, or a test stand-in)."""

    @property
    def latent_dim(self) -> int: ...

    def decode(self, z: np.ndarray) -> Graph: ...


@dataclass
class Candidate:
    """A design proposed by a searcher. ``latent`` is the point it was decoded from (latent methods);
    ``rules`` its rule sequence when known; ``info`` is stored with the evaluation (JSON-ready).
    ``graph`` is None when the searcher failed to produce one (a failed decode; ``info["error"]``
    says why): the runner records it as an invalid design (``build_error``). ``replicate``: evaluate
    the design again even if the run has evaluated it (with the step's own MPPI seed), as a counted
    *replicate* rather than a repeat answered from the cache (``Record.replicate_of``)."""

    graph: Graph | None
    latent: np.ndarray | None = None
    rules: tuple[int, ...] | None = None
    info: dict[str, Any] = field(default_factory=dict)
    replicate: bool = False


@dataclass
class Record:
    """One design sent to the evaluator, or one repeat answered from the run's cache.

    ``step`` numbers every record of a run from 0. ``counted`` records use up the budget;
    ``eval_index`` numbers them from 1 (None for records that do not count: repeats, and invalid
    designs that the method resamples). ``reward`` follows the method's invalid policy: the GLSO
    scores (3.8 self-collision, 4.0 blow-up) for ``glso``, None for rejected designs. A *replicate*
    (a design the run had evaluated, simulated again on the searcher's request with this step's MPPI
    seed) is an ordinary evaluation (``repeat`` false, counted like any other) whose ``info`` holds
    ``replicate_of``, the step of the design's first evaluation.
    """

    step: int
    eval_index: int | None
    latent: np.ndarray | None
    design_json: str
    design_hash: str
    reward: float | None
    valid: bool
    reason: str | None
    seconds: float
    physics_steps: int
    repeat: bool
    repeat_of: int | None
    counted: bool
    mppi_seed: int
    threads: int
    info: dict[str, Any] = field(default_factory=dict)
    inputs: np.ndarray | None = None  # executed MPPI inputs, dof x control steps

    @property
    def replicate_of(self) -> int | None:
        """The step of the design's first evaluation when this record is a replicate, else None."""
        value = self.info.get("replicate_of")
        return None if value is None else int(value)

    def design(self):
        """The stored design as a ``glso.design.design_file.Design``."""
        from glso.design.design_file import loads_design

        return loads_design(self.design_json, f"<step {self.step}>")

    @property
    def rules(self) -> tuple[int, ...] | None:
        data = json.loads(self.design_json)
        rules = data.get("rules")
        return None if rules is None else tuple(rules)


@dataclass
class SearchContext:
    """What a searcher is built from."""

    method: str
    task: Task
    seed: int
    budget: int
    grammar: Grammar
    options: dict[str, Any]
    decoder: LatentDecoder | None = None

    def rng(self, step: int, stream: int = 0) -> np.random.Generator:
        """A numpy generator for ``step``: a function of (seed, step, stream) only."""
        return np.random.default_rng(np.random.SeedSequence([int(self.seed), int(step), 0x5EA2C4, stream]))

    def pyrandom(self, step: int, stream: int = 0) -> random.Random:
        """A ``random.Random`` for ``step`` (grammar derivations), a function of (seed, step, stream)."""
        return random.Random(f"glso-search:{int(self.seed)}:{int(step)}:{stream}")


class Searcher:
    """Base class of search methods. Subclasses implement ``ask`` and ``tell``."""

    def __init__(self, context: SearchContext) -> None:
        self.context = context
        self.n_told = 0

    def ask(self) -> Candidate:
        raise NotImplementedError

    def tell(self, record: Record) -> None:
        """Learn from one record. Subclasses should call ``super().tell(record)``."""
        self.n_told += 1

    def restore(self, records: Sequence[Record]) -> None:
        """Rebuild the state from a run's stored records (in step order)."""
        for record in records:
            self.tell(record)


def decode_candidate(decoder: Any, z: np.ndarray, info: dict[str, Any]) -> Candidate:
    """The candidate of latent point ``z``: its decoded design, or, where decoding fails, no design and
    the error in ``info`` (the runner records it as a build error, GLSO's score 3.8)."""
    try:
        graph = decoder.decode(z)
    except GlsoError as exc:
        info["error"] = " ".join(str(exc).split())
        info["decoded"] = getattr(exc, "key", None)
        graph = None
    return Candidate(graph, latent=z, info=info)


__all__ = [
    "Candidate",
    "LatentDecoder",
    "Record",
    "SearchContext",
    "SearchError",
    "Searcher",
    "decode_candidate",
]
