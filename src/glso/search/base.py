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

Pending evaluations (``glso optimize --parallel Q``, docs/search.md): the runner calls
``add_pending(candidate, design_hash)`` after every ``ask`` and ``tell`` when its evaluation has
come back, so several candidates can be out at once. ``ask`` seeds its streams with ``n_asked`` (told
plus pending: the ask's own index, equal to the step in a sequential run), so two asks before a tell
draw from different streams; ``pending`` holds what is out, and each method decides how it conditions
on it. A record's ask index is ``ask_index(record)`` (``info["ask"]`` in a parallel run, else its step).
"""

from __future__ import annotations

import random
from collections.abc import Container, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from glso.design.design_file import record_key
from glso.errors import GlsoError, SearchError
from glso.records.record import Record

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
class SearchContext:
    """What a searcher is built from."""

    method: str
    task: Task
    seed: int
    budget: int
    grammar: Grammar
    options: dict[str, Any]
    decoder: LatentDecoder | None = None

    #: Evaluations the runner keeps in flight at once (``--parallel``; 1: the sequential search).
    parallel: int = 1

    def rng(self, step: int, stream: int = 0) -> np.random.Generator:
        """A numpy generator for ``step``: a function of (seed, step, stream) only."""
        return np.random.default_rng(np.random.SeedSequence([int(self.seed), int(step), 0x5EA2C4, stream]))

    def pyrandom(self, step: int, stream: int = 0) -> random.Random:
        """A ``random.Random`` for ``step`` (grammar derivations), a function of (seed, step, stream)."""
        return random.Random(f"glso-search:{int(self.seed)}:{int(step)}:{stream}")


def ask_index(record: Record) -> int:
    """The index of the ``ask`` that proposed ``record``: ``info["ask"]`` in a parallel run (whose
    records are stored in completion order), else its step."""
    value = (getattr(record, "info", None) or {}).get("ask")
    return record.step if value is None else int(value)


@dataclass
class Pending:
    """A candidate out for evaluation: its ask index, the candidate and its design hash."""

    ask: int
    candidate: Candidate
    design_hash: str
    told: int = 0  # records told when it was asked (a replaying restore asks it again there)


class Searcher:
    """Base class of search methods. Subclasses implement ``ask`` and ``tell``."""

    def __init__(self, context: SearchContext) -> None:
        self.context = context
        self.n_told = 0
        #: Candidates asked for and not told yet, by ask index (``add_pending``).
        self.in_flight: dict[int, Pending] = {}

    @property
    def n_asked(self) -> int:
        """Candidates asked for so far (told plus pending): the index of the next ``ask``."""
        return self.n_told + len(self.in_flight)

    def ask(self) -> Candidate:
        raise NotImplementedError

    def add_pending(self, candidate: Candidate, design_hash: str, ask: int | None = None) -> None:
        """Note that ``candidate`` is out for evaluation: the latest ``ask`` (``ask`` None), or one
        re-issued on resume with its stored ask index. Subclasses that condition on pending
        evaluations extend this."""
        index = self.n_asked if ask is None else int(ask)
        self.in_flight[index] = Pending(index, candidate, design_hash)

    def tell(self, record: Record) -> None:
        """Learn from one record. Subclasses should call ``super().tell(record)``."""
        self.in_flight.pop(ask_index(record), None)
        self.n_told += 1

    def restore(self, records: Sequence[Record], pending: Sequence[Pending] = ()) -> None:
        """Rebuild the state from a run's stored records (in step order) and, on the resume of a
        parallel run, the evaluations that were in flight (``pending``, re-issued by the runner)."""
        for record in records:
            self.tell(record)
        for item in pending:
            self.add_pending(item.candidate, item.design_hash, ask=item.ask)


def decode_candidate(
    decoder: LatentDecoder,
    z: np.ndarray,
    info: dict[str, Any],
    decoded: tuple[np.ndarray, Graph] | None = None,
) -> Candidate:
    """The candidate of latent point ``z``: its decoded design, or, where decoding fails, no design and
    the error in ``info`` (the runner records it as a build error, GLSO's score 3.8). ``decoded``, a
    (point, graph) pair decoded already (``decode_new``), gives the graph when its point is ``z``."""
    if decoded is not None and decoded[0] is z:
        return Candidate(decoded[1], latent=z, info=info)
    try:
        graph = decoder.decode(z)
    except GlsoError as exc:
        info["error"] = " ".join(str(exc).split())
        info["decoded"] = getattr(exc, "key", None)
        graph = None
    return Candidate(graph, latent=z, info=info)


def decode_or_none(decoder: LatentDecoder, z: np.ndarray) -> Graph | None:
    """The design ``z`` decodes to, or None where decoding fails."""
    try:
        return decoder.decode(z)
    except GlsoError:
        return None


def decode_new(
    searcher: Searcher, decoder: LatentDecoder, z: np.ndarray, seen: Container[str]
) -> Graph | None:
    """The design ``z`` decodes to where it is new to ``searcher``'s run: it decodes (a failed
    decode is no new design) and its record key is neither in ``seen`` (the designs told) nor that
    of an evaluation out (a parallel run); else None. Draws no random numbers."""
    graph = decode_or_none(decoder, z)
    if graph is None:
        return None
    key = record_key(graph, searcher.context.grammar)
    if key in seen or any(p.design_hash == key for p in searcher.in_flight.values()):
        return None
    return graph


__all__ = [
    "Candidate",
    "LatentDecoder",
    "Pending",
    "Record",
    "SearchContext",
    "SearchError",
    "Searcher",
    "ask_index",
    "decode_candidate",
    "decode_new",
    "decode_or_none",
]
