"""The searcher interface, the records a run produces, and the method registry.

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

New methods register with ``register_method``; the runner and the command line look them up by name.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from glso.errors import GlsoError
from glso.records.record import Record

if TYPE_CHECKING:
    from glso.control.task import Task
    from glso.grammar.grammar import Grammar
    from glso.grammar.graph import Graph


class SearchError(GlsoError):
    """A search cannot be set up or continued (bad method, options, model or store)."""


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


@dataclass(frozen=True)
class MethodSpec:
    """A registered search method.

    ``factory`` is a callable ``(SearchContext) -> Searcher`` or a ``"module:attribute"`` string
    imported on first use (so listing methods stays cheap). ``invalid_policy`` is the evaluator's
    policy (``glso.control.evaluate.SCORE_INVALID``: scored invalid designs; ``REJECT_INVALID``:
    reward None). ``counts_invalid``: whether
    an invalid design uses up budget (False: the method resamples, as RoboGrammar's searches do).
    ``uses_model``: the method decodes latent points and needs ``--model``. ``defaults``: its options.
    ``compatible``: options added to ``defaults`` after runs may have been stored, each with the value
    that does what the method did before the option existed; a stored run without one of them is
    taken to have run with that value (``stored_options``), so it resumes when the options now in
    force have that value too, and refuses to resume (as for any changed setting) when they do not.
    """

    name: str
    factory: Callable[[SearchContext], Searcher] | str
    description: str = ""
    invalid_policy: str = "reject"
    counts_invalid: bool = False
    uses_model: bool = False
    defaults: dict[str, Any] = field(default_factory=dict)
    compatible: dict[str, Any] = field(default_factory=dict)

    def build(self, context: SearchContext) -> Searcher:
        factory = self.factory
        if isinstance(factory, str):
            module, _, attr = factory.partition(":")
            factory = getattr(importlib.import_module(module), attr)
        return factory(context)

    def resolve_options(self, options: dict[str, Any] | None) -> dict[str, Any]:
        """Defaults updated with ``options``; unknown names or wrongly typed values raise."""
        resolved = dict(self.defaults)
        for key, value in (options or {}).items():
            if key not in self.defaults:
                known = ", ".join(sorted(self.defaults)) or "none"
                raise SearchError(f"method {self.name!r} has no option {key!r} (options: {known})")
            default = self.defaults[key]
            if isinstance(default, bool):
                if not isinstance(value, bool):
                    raise SearchError(f"option {key!r} of {self.name!r} must be true or false")
            elif isinstance(default, int) and not isinstance(default, bool):
                if isinstance(value, bool) or not isinstance(value, int):
                    raise SearchError(f"option {key!r} of {self.name!r} must be an integer")
            elif isinstance(default, float):
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise SearchError(f"option {key!r} of {self.name!r} must be a number")
                value = float(value)
            resolved[key] = value
        return resolved

    def stored_options(self, resolved: dict[str, Any]) -> dict[str, Any]:
        """A stored run's resolved options, completed with the ``compatible`` values it predates."""
        return {**{k: v for k, v in self.compatible.items() if k not in resolved}, **resolved}

    def changed_options(self, options: dict[str, Any]) -> dict[str, Any]:
        """The options that differ from the defaults (what identifies a run besides its other keys)."""
        return {k: v for k, v in sorted(options.items()) if self.defaults.get(k, object()) != v}


_METHODS: dict[str, MethodSpec] = {}

#: Modules of glso that register further methods when imported (loaded on the first registry lookup).
PLUGIN_MODULES = ("glso.search.baselines",)
#: Entry-point group through which other packages can register methods: each entry point names a
#: ``MethodSpec``, or a callable that registers methods (or returns a ``MethodSpec``).
ENTRY_POINT_GROUP = "glso.search_methods"
_plugins_loaded = False


def register_method(spec: MethodSpec) -> MethodSpec:
    """Add (or replace) a search method in the registry."""
    _METHODS[spec.name] = spec
    return spec


def _load_plugins() -> None:
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for module in PLUGIN_MODULES:
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:  # the plugin exists but one of its imports is missing
                raise

    for entry in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        target = entry.load()
        if callable(target) and not isinstance(target, MethodSpec):
            target = target()
        if isinstance(target, MethodSpec):
            register_method(target)


def method_names() -> list[str]:
    _load_plugins()
    return list(_METHODS)


def get_method(name: str) -> MethodSpec:
    _load_plugins()
    key = str(name).strip().lower()
    if key not in _METHODS:
        raise SearchError(f"unknown search method {name!r}; valid methods: {', '.join(_METHODS)}")
    return _METHODS[key]


def decode_candidate(decoder: LatentDecoder, z: np.ndarray, info: dict[str, Any]) -> Candidate:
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
    "MethodSpec",
    "SearchContext",
    "SearchError",
    "Searcher",
    "decode_candidate",
    "get_method",
    "method_names",
    "register_method",
]
