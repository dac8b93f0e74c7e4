"""Design search: the searcher interface, the built-in methods and the resumable runner.

Built-in methods (``glso.search.base.get_method``):

* ``glso`` -- GLSO's Bayesian optimisation in a VAE's latent space (``glso.search.latent_bo``);
* ``glso-turbo`` -- glso's noise-aware trust-region BO in the same space (``glso.search.turbo``);
* ``random`` -- random grammar derivations (``glso.search.random_search``);
* ``latent-random`` -- glso's prior-only control: uniform latent points decoded, no BO
  (``glso.search.latent_random``).

Other methods register a ``MethodSpec`` with ``register_method``; nothing else needs to change.
"""

from __future__ import annotations

from .base import (
    Candidate,
    LatentDecoder,
    MethodSpec,
    SearchContext,
    Searcher,
    SearchError,
    get_method,
    method_names,
    register_method,
)
from .turbo import TURBO_DEFAULTS

#: Options of the ``glso`` method and their defaults (GLSO's ``run_bo.py``; docs/search.md).
GLSO_DEFAULTS = {
    "init": 50,
    "explore_every": 10,
    "domain_reduction": True,
    "bound": 3.0,
    "xi": 0.01,
    "noise": 1e-3,
    "min_window": 0.5,
    "gamma_osc": 0.7,
    "gamma_pan": 1.0,
    "eta": 0.9,
    "n_warmup": 10000,
    "n_starts": 10,
    "gp_restarts": 5,
    # glso's addition (not GLSO's): scan this many log-spaced length scales before the GP fit, so
    # L-BFGS-B does not stop on the likelihood's flat white-noise plateau; 0 fits as scikit-learn does
    "gp_scan": 32,
    # glso's addition (not GLSO's): restart the domain-reduction window after this many consecutive
    # repeats; 0 never restarts (glso.search.latent_bo)
    "repeat_restart": 25,
    # glso's addition (not GLSO's), off by default: refit the GP in full (the starts above) only every
    # gp_warm-th iteration and otherwise run L-BFGS-B from the previous step's length scale alone
    "gp_warm": 0,
    # glso's addition (not GLSO's), off by default: an EI step takes the best-EI point of at most
    # novel_tries decoded designs that the run has not recorded yet (0: the EI maximum, as GLSO)
    "novel_tries": 0,
}
#: glso options added after runs were stored, at the values that reproduce the earlier behaviour.
GLSO_COMPATIBLE = {"gp_warm": 0, "novel_tries": 0}

register_method(
    MethodSpec(
        name="glso",
        factory="glso.search.latent_bo:make_searcher",
        description="GLSO: Bayesian optimisation (GP + EI, domain reduction) in a VAE latent space",
        invalid_policy="glso",
        counts_invalid=True,
        uses_model=True,
        defaults=GLSO_DEFAULTS,
        compatible=GLSO_COMPATIBLE,
    )
)
#: Options of the ``latent-random`` method (``glso.search.latent_random``): the box's half-width.
LATENT_RANDOM_DEFAULTS = {"bound": 3.0}

register_method(
    MethodSpec(
        name="latent-random",
        factory="glso.search.latent_random:make_searcher",
        description="uniform latent points decoded, no BO: glso's initial points continued to the budget",
        invalid_policy="glso",
        counts_invalid=True,
        uses_model=True,
        defaults=LATENT_RANDOM_DEFAULTS,
    )
)
register_method(
    MethodSpec(
        name="glso-turbo",
        factory="glso.search.turbo:make_searcher",
        description="noise-aware trust-region BO (learned noise, log NEI, new designs) in a VAE latent space",
        invalid_policy="glso",
        counts_invalid=True,
        uses_model=True,
        defaults=TURBO_DEFAULTS,
    )
)
register_method(
    MethodSpec(
        name="random",
        factory="glso.search.random_search:make_searcher",
        description="random grammar derivations; invalid designs resampled (RoboGrammar)",
        invalid_policy="reject",
        counts_invalid=False,
        uses_model=False,
        defaults={"max_depth": 40},
    )
)

__all__ = [
    "GLSO_DEFAULTS",
    "LATENT_RANDOM_DEFAULTS",
    "Candidate",
    "LatentDecoder",
    "MethodSpec",
    "SearchContext",
    "SearchError",
    "Searcher",
    "get_method",
    "method_names",
    "register_method",
]
