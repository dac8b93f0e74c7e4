"""Design search: the searcher interface, the built-in methods and the resumable runner.

Built-in methods (``glso.search.registry``, their options in ``glso.search.methods``):

* ``glso`` -- GLSO's Bayesian optimisation in a VAE's latent space (``glso.search.latent_bo``);
* ``latent-random`` -- glso's prior-only control: uniform latent points decoded, no BO
  (``glso.search.latent_random``);
* ``glso-turbo`` -- glso's noise-aware trust-region BO in the same space (``glso.search.turbo``);
* ``random`` -- random grammar derivations (``glso.search.random_search``);
* ``mcts``, ``ghs``, ``ga`` -- the paper's baselines (``glso.search.mcts``, ``ghs``, ``ga``;
  docs/baselines.md).

A new method is one module (its options dataclass and its ``Searcher``) plus one ``register_method``
call (docs/search.md, *Adding a method*); nothing else needs to change.

The names below are loaded on first use, so that ``import glso.search.options`` (and the registry)
stays free of numpy and torch.
"""

from __future__ import annotations

import importlib
from typing import Any

#: Public name -> the module of ``glso.search`` that defines it.
_EXPORTS = {
    "Candidate": "base",
    "LatentDecoder": "base",
    "Record": "base",
    "SearchContext": "base",
    "Searcher": "base",
    "SearchError": "base",
    "MethodSpec": "registry",
    "get_method": "registry",
    "method_names": "registry",
    "register_method": "registry",
    "MethodOptions": "options",
    "MethodOptionError": "options",
    "option": "options",
    "Flag": "options",
    "Integer": "options",
    "Number": "options",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'glso.search' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
