"""The options of glso's built-in search methods, one frozen dataclass each (``glso.search.options``).

Each class is the one declaration of its method's options: names, types, defaults, constraints and
what they do. docs/search.md and docs/baselines.md describe the methods; the registry
(``glso.search.registry``) pairs each class with its searcher. The defaults are those the methods had
as dicts before (glso 0.2.0), so stored runs keep their keys and resume (tests/search/test_stored_options.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from glso.grammar.derive import MAX_DEPTH

from .options import Flag, Integer, MethodOptions, Number, option

POSITIVE = Number(min=0, min_open=True)
NON_NEGATIVE = Number(min=0)


@dataclass(frozen=True)
class GlsoOptions(MethodOptions):
    """``glso``: GLSO's Bayesian optimisation in a VAE's latent space (``glso.search.latent_bo``)."""

    method: ClassVar[str] = "glso"

    init: int = option(50, Integer(min=0), "uniform initial points of the latent box")
    explore_every: int = option(
        10, Integer(min=0), "every n-th iteration a uniform point in the window (0: none)"
    )
    domain_reduction: bool = option(True, Flag(), "sequential domain reduction of the search window")
    bound: float = option(3.0, POSITIVE, "half-width of the latent box [-bound, bound]^d")
    xi: float = option(0.01, Number(), "EI's exploration margin")
    noise: float = option(1e-3, POSITIVE, "the GP's fixed noise on the standardised scale")
    min_window: float = option(0.5, NON_NEGATIVE, "domain reduction's minimum window width")
    gamma_osc: float = option(0.7, POSITIVE, "domain reduction's shrinkage when the optimum oscillates")
    gamma_pan: float = option(1.0, POSITIVE, "domain reduction's shrinkage when the optimum pans")
    eta: float = option(0.9, POSITIVE, "domain reduction's zoom factor")
    n_warmup: int = option(10000, Integer(min=1), "uniform points tried by the EI maximisation")
    n_starts: int = option(10, Integer(min=0), "L-BFGS-B starts of the EI maximisation")
    gp_restarts: int = option(5, Integer(min=0), "random restarts of the GP fit")
    # glso's addition (not GLSO's): scan this many log-spaced length scales before the GP fit, so
    # L-BFGS-B does not stop on the likelihood's flat white-noise plateau; 0 fits as scikit-learn does
    gp_scan: int = option(
        32, Integer(min=0), "length scales scanned before the GP fit (0: scikit-learn's starts only)"
    )
    # glso's addition (not GLSO's): restart the domain-reduction window after this many consecutive
    # repeats; 0 never restarts
    repeat_restart: int = option(
        25, Integer(min=0), "restart the window after this many repeats in a row (0: never)"
    )
    # glso's addition (not GLSO's), off by default: refit the GP in full only every gp_warm-th
    # iteration and otherwise run L-BFGS-B from the previous step's length scale alone
    gp_warm: int = option(
        0, Integer(min=0), "full GP fit every n-th step, warm fits between (0: always full)", compatible=0
    )
    # glso's addition (not GLSO's), off by default: an EI step takes the best-EI point of at most
    # novel_tries decoded designs that the run has not recorded yet (0: the EI maximum, as GLSO)
    novel_tries: int = option(
        0, Integer(min=0), "best-EI points decoded to find a new design (0: the EI maximum)", compatible=0
    )


@dataclass(frozen=True)
class LatentRandomOptions(MethodOptions):
    """``latent-random``: glso's uniform latent points without the BO (``glso.search.latent_random``)."""

    method: ClassVar[str] = "latent-random"

    bound: float = option(3.0, POSITIVE, "half-width of the latent box [-bound, bound]^d")


@dataclass(frozen=True)
class TurboOptions(MethodOptions):
    """``glso-turbo``: noise-aware trust-region BO in the latent space (``glso.search.turbo``)."""

    method: ClassVar[str] = "glso-turbo"

    init: int = option(50, Integer(min=0), "uniform initial points (glso's)")
    bound: float = option(3.0, POSITIVE, "half-width of the latent box [-bound, bound]^d")
    noise_model: bool = option(True, Flag(), "learn the noise (false: GLSO's fixed noise, log EI)")
    trust_region: bool = option(True, Flag(), "search a trust region around the incumbent (false: the box)")
    novel_tries: int = option(64, Integer(min=0), "ranked candidates decoded to find a new design")
    replicate_share: float = option(
        0.1, Number(min=0, max=1, max_open=True), "share of re-evaluations of the incumbent"
    )
    replicate_max: int = option(4, Integer(min=1), "evaluations of one design at most")
    tr_length: float = option(0.8, Number(min="tr_min", max="tr_max"), "the trust region's initial side")
    tr_min: float = option(0.0078125, POSITIVE, "side below which the region restarts (0.5 ** 7, TuRBO's)")
    tr_max: float = option(1.6, POSITIVE, "the region's largest side")
    tr_succ: int = option(3, Integer(min=1), "successes in a row that double the side")
    tr_fail: int = option(8, Integer(min=1), "failures in a row that halve the side")
    tr_margin: float = option(1.0, NON_NEGATIVE, "noise sds above the incumbent's mean that make a success")
    gp_warm: int = option(10, Integer(min=1), "full GP fit every n-th step, warm fits between")
    gp_fit_max: int = option(300, Integer(min=2), "points the hyperparameters are fitted on at most")
    nei_baseline: int = option(32, Integer(min=1), "baseline points of log noisy EI")
    mc_samples: int = option(128, Integer(min=1), "quasi-Monte Carlo samples of log noisy EI")
    raw_samples: int = option(512, Integer(min=1), "candidate points of the acquisition maximisation")
    n_starts: int = option(8, Integer(min=1, max="raw_samples"), "L-BFGS-B starts among the candidates")


@dataclass(frozen=True)
class RandomOptions(MethodOptions):
    """``random``: RoboGrammar's random derivations (``glso.search.random_search``)."""

    method: ClassVar[str] = "random"

    max_depth: int = option(
        MAX_DEPTH, Integer(min=1), "rule applications of a walk at most (then it restarts)"
    )


@dataclass(frozen=True)
class MCTSOptions(MethodOptions):
    """``mcts``: RoboGrammar's MCTS over rule applications (``glso.search.mcts``)."""

    method: ClassVar[str] = "mcts"

    max_depth: int = option(MAX_DEPTH, Integer(min=1), "rule applications of a design at most")
    max_tries: int = option(1000, Integer(min=1), "rollouts per iteration before it gives up (RoboGrammar's)")
    amaf_threshold: float = option(10.0, NON_NEGATIVE, "RoboGrammar's AMAF threshold k")


@dataclass(frozen=True)
class GHSOptions(MethodOptions):
    """``ghs``: RoboGrammar's Graph Heuristic Search (``glso.search.ghs``; docs/baselines.md)."""

    method: ClassVar[str] = "ghs"

    num_iterations: int = option(2000, Integer(min=1), "the epsilon schedule's length in epochs")
    eps_start: float = option(1.0, Number(min=0, max=1), "exploration probability at the start")
    eps_end: float = option(0.1, Number(min=0, max=1), "exploration probability at the end")
    eps_decay: float = option(0.3, POSITIVE, "the schedule's decay, as a share of num_iterations")
    num_samples: int = option(16, Integer(min=1), "designs drawn per epoch, the best predicted proposed")
    depth: int = option(MAX_DEPTH, Integer(min=1), "rule applications of a design at most")
    opt_iter: int = option(25, Integer(min=0), "value-network training steps per epoch")
    batch_size: int = option(32, Integer(min=1), "training batch size")
    lr: float = option(1e-4, POSITIVE, "Adam's learning rate")
    max_nodes: int = option(80, Integer(min=1), "nodes of a graph the value network takes")
    pool_capacity: int = option(10_000_000, Integer(min=1), "states kept in the replay pool")
    invalid_reward: float = option(-2.0, Number(), "training target of a design that blows up")
    float64: bool = option(False, Flag(), "the value network in double precision")
    max_attempts: int = option(100_000, Integer(min=1), "attempts to draw a valid design")
    prefer_new: bool = option(True, Flag(), "redraw when every drawn design was evaluated")
    redraws: int = option(10, Integer(min=0), "redraws at most when prefer_new")


@dataclass(frozen=True)
class GAOptions(MethodOptions):
    """``ga``: an NGE-style genetic algorithm on labelled link trees (``glso.search.ga``)."""

    method: ClassVar[str] = "ga"

    pop_size: int = option(50, Integer(min=1), "designs kept between generations")
    n_children: int = option(10, Integer(min=1), "children evaluated per generation")
    n_candidates: int = option(200, Integer(min=1), "children screened by the surrogate per generation")
    tournament: int = option(3, Integer(min=1), "tournament size of parent selection")
    max_links: int = option(40, Integer(min=1), "links of a child at most")
    ensemble: int = option(8, Integer(min=1), "bootstrap ridge regressions of the surrogate")
    ridge: float = option(1.0, POSITIVE, "the surrogate's ridge penalty")
    ucb_beta: float = option(1.0, NON_NEGATIVE, "UCB's weight of the ensemble's standard deviation")
    max_depth: int = option(MAX_DEPTH, Integer(min=1), "rule applications of an initial design at most")


__all__ = [
    "GAOptions",
    "GHSOptions",
    "GlsoOptions",
    "LatentRandomOptions",
    "MCTSOptions",
    "RandomOptions",
    "TurboOptions",
]
