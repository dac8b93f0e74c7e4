"""The method registry: each search method's name, options class and searcher factory, in one table.

A method is one ``MethodSpec``: its name (part of stored run keys, plans and record file names), its
options dataclass (``glso.search.options``; the built-in ones in ``glso.search.methods``), its searcher
factory (a callable or a ``"module:attribute"`` string imported when a run builds its searcher, so that
looking up a method imports neither numpy nor torch) and its evaluation accounting:

* ``invalid_policy`` -- the evaluator's policy for invalid designs: ``glso`` (GLSO's scores, 3.8
  self-collision or a graph that cannot be built, 4.0 blow-up) or ``reject`` (reward null);
* ``counts_invalid`` -- whether an invalid design uses budget (False: the method resamples it, as
  RoboGrammar's searches do);
* ``uses_model`` -- the method decodes latent points and needs ``--model``.

The built-in methods follow their original code (docs/search.md, docs/baselines.md): ``random`` and
``mcts`` resample invalid designs (RoboGrammar's ``RandomSearch`` and ``RobotDesignEnv``); ``ghs``
filters self-colliding designs before proposing one, and a proposed design that blows up still uses
its epoch and is trained on with ``invalid_reward``; ``ga`` discards self-colliding children without
an evaluation, and a child that blows up is resampled.

Other methods register with ``register_method`` (in code) or through the entry-point group
``glso.methods`` (other packages: an entry point names a ``MethodSpec``, or a callable that registers
methods or returns a ``MethodSpec``), loaded on the first lookup, as ``glso.tasks`` entry points are
for tasks (``glso.control.task``). A built-in method's name cannot be taken.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from glso.errors import SearchError
from glso.plugins import EntryPointGroup

from .methods import (
    GAOptions,
    GHSOptions,
    GlsoOptions,
    LatentRandomOptions,
    MCTSOptions,
    RandomOptions,
    TurboOptions,
)
from .options import MethodOptions, NoOptions, changed_options

if TYPE_CHECKING:
    from .base import SearchContext, Searcher

#: The evaluator's policies for invalid designs (``glso.control.evaluate``).
INVALID_POLICIES = ("reject", "glso")


@dataclass(frozen=True)
class MethodSpec:
    """A registered search method (module docstring). ``options`` is its options dataclass: the one
    declaration of the option names, types, defaults and constraints, and the one place they are
    checked (``parse``)."""

    name: str
    factory: Callable[[SearchContext], Searcher] | str
    options: type[MethodOptions] = NoOptions
    description: str = ""
    invalid_policy: str = "reject"
    counts_invalid: bool = False
    uses_model: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.options, type) or not issubclass(self.options, MethodOptions):
            raise SearchError(f"method {self.name!r}: options must be a MethodOptions dataclass")
        if self.invalid_policy not in INVALID_POLICIES:
            raise SearchError(
                f"method {self.name!r}: invalid_policy {self.invalid_policy!r} is not one of "
                f"{', '.join(INVALID_POLICIES)}"
            )

    def build(self, context: SearchContext) -> Searcher:
        factory = self.factory
        if isinstance(factory, str):
            module, _, attr = factory.partition(":")
            factory = getattr(importlib.import_module(module), attr)
        return factory(context)

    def parse(self, options: Mapping[str, Any] | None) -> MethodOptions:
        """The method's options with ``options`` changed from the defaults, checked: an unknown name or
        a bad value raises ``MethodOptionError`` (``option 'METHOD.NAME': ...``)."""
        return self.options.from_dict(options, self.name)

    def resolve_options(self, options: Mapping[str, Any] | None) -> dict[str, Any]:
        """Every option in force with ``options`` changed (what a run stores as ``resolved_options``)."""
        return self.parse(options).to_dict()

    @property
    def defaults(self) -> dict[str, Any]:
        """Every option at its default."""
        return self.options.defaults()

    @property
    def compatible(self) -> dict[str, Any]:
        """Options added after runs were stored, with the values that reproduce the method before."""
        return self.options.compatible()

    def stored_options(self, resolved: Mapping[str, Any]) -> dict[str, Any]:
        """A stored run's resolved options, completed with the ``compatible`` values it predates."""
        return self.options.stored(resolved)

    def changed_options(self, options: Mapping[str, Any]) -> dict[str, Any]:
        """The options that differ from the defaults (what identifies a run besides its other keys)."""
        return changed_options(options, self.defaults)


#: glso's own methods, in the order ``method_names`` lists them.
BUILTIN_METHODS = (
    MethodSpec(
        name="glso",
        factory="glso.search.latent_bo:make_searcher",
        options=GlsoOptions,
        description="GLSO: Bayesian optimisation (GP + EI, domain reduction) in a VAE latent space",
        invalid_policy="glso",
        counts_invalid=True,
        uses_model=True,
    ),
    MethodSpec(
        name="latent-random",
        factory="glso.search.latent_random:make_searcher",
        options=LatentRandomOptions,
        description="uniform latent points decoded, no BO: glso's initial points continued to the budget",
        invalid_policy="glso",
        counts_invalid=True,
        uses_model=True,
    ),
    MethodSpec(
        name="glso-turbo",
        factory="glso.search.turbo:make_searcher",
        options=TurboOptions,
        description="noise-aware trust-region BO (learned noise, log NEI, new designs) in a VAE latent space",
        invalid_policy="glso",
        counts_invalid=True,
        uses_model=True,
    ),
    MethodSpec(
        name="random",
        factory="glso.search.random_search:make_searcher",
        options=RandomOptions,
        description="random grammar derivations; invalid designs resampled (RoboGrammar)",
        invalid_policy="reject",
        counts_invalid=False,
    ),
    MethodSpec(
        name="mcts",
        factory="glso.search.mcts:make_searcher",
        options=MCTSOptions,
        description="RoboGrammar's MCTS over rule applications (max-Q, AMAF, transpositions, blocking)",
        invalid_policy="reject",
        counts_invalid=False,
    ),
    MethodSpec(
        name="ghs",
        factory="glso.search.ghs:make_searcher",
        options=GHSOptions,
        description="RoboGrammar's Graph Heuristic Search (GNN value function over partial designs)",
        invalid_policy="reject",
        counts_invalid=True,
    ),
    MethodSpec(
        name="ga",
        factory="glso.search.ga:make_searcher",
        options=GAOptions,
        description="NGE-style genetic algorithm on labelled link trees, surrogate-UCB child screening",
        invalid_policy="reject",
        counts_invalid=False,
    ),
)

#: Entry-point group through which other packages register methods (module docstring).
ENTRY_POINT_GROUP = "glso.methods"

_METHODS: dict[str, MethodSpec] = {spec.name: spec for spec in BUILTIN_METHODS}
_BUILTIN = frozenset(_METHODS)


def register_method(spec: MethodSpec) -> MethodSpec:
    """Add (or replace) a search method; a built-in method's name is refused."""
    key = spec.name.strip().lower()
    if key != spec.name or not key:
        raise SearchError(f"register_method: {spec.name!r}: a method's name is lower case, without spaces")
    if key in _BUILTIN and _METHODS[key] is not spec:
        raise SearchError(f"register_method: {spec.name!r} is a built-in method's name")
    _METHODS[key] = spec
    return spec


#: The ``ENTRY_POINT_GROUP`` entry points, loaded on the first lookup.
_PLUGINS = EntryPointGroup(ENTRY_POINT_GROUP, MethodSpec, register_method)


def method_names() -> list[str]:
    """The built-in methods, then the registered ones."""
    _PLUGINS.load()
    return list(_METHODS)


def get_method(name: str) -> MethodSpec:
    _PLUGINS.load()
    key = str(name).strip().lower()
    if key not in _METHODS:
        raise SearchError(f"unknown search method {name!r}; valid methods: {', '.join(_METHODS)}")
    return _METHODS[key]


def describe_method(name: str) -> dict[str, Any]:
    """A method as JSON-ready data: its accounting and every option (name, type, default, constraint,
    what it does); ``glso methods show``."""
    spec = get_method(name)
    compatible = spec.compatible
    return {
        "name": spec.name,
        "description": spec.description,
        "builtin": spec.name in _BUILTIN,
        "invalid_policy": spec.invalid_policy,
        "counts_invalid": spec.counts_invalid,
        "uses_model": spec.uses_model,
        "options": [
            {"name": key, "type": type(default).__name__, "default": default, "constraint": check, "doc": doc}
            | ({"compatible": compatible[key]} if key in compatible else {})
            for key, default, check, doc in spec.options.describe()
        ],
    }


__all__ = [
    "BUILTIN_METHODS",
    "ENTRY_POINT_GROUP",
    "INVALID_POLICIES",
    "MethodSpec",
    "describe_method",
    "get_method",
    "method_names",
    "register_method",
]
