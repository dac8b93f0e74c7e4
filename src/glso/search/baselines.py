"""Registration of the paper's baselines: ``mcts``, ``ghs`` and ``ga`` (docs/baselines.md).

Importing this module registers the three methods; their implementations (and torch, for ``ghs``) are
imported only when a run builds a searcher. Accounting follows the original code of each method:

* ``mcts`` -- RoboGrammar's ``RobotDesignEnv``: invalid designs (self-collision, blow-up) are resampled
  without using budget (``counts_invalid=False``);
* ``ghs`` -- the searcher filters self-colliding designs itself before proposing one; a proposed design
  that blows up still uses its epoch and is trained on with the score -2.0 (``counts_invalid=True``);
* ``ga`` -- children that self-collide are discarded by the searcher without an evaluation; a proposed
  child that blows up is resampled without using budget (``counts_invalid=False``).
"""

from __future__ import annotations

from typing import Any

from .base import MethodSpec, register_method
from .ga import GA_DEFAULTS
from .mcts import MCTS_DEFAULTS

#: GHS's options (docs/baselines.md). They live here rather than in ``glso.search.ghs`` so that looking
#: up a method does not import torch.
GHS_DEFAULTS: dict[str, Any] = {
    "num_iterations": 2000,
    "eps_start": 1.0,
    "eps_end": 0.1,
    "eps_decay": 0.3,
    "num_samples": 16,
    "depth": 40,
    "opt_iter": 25,
    "batch_size": 32,
    "lr": 1e-4,
    "max_nodes": 80,
    "pool_capacity": 10_000_000,
    "invalid_reward": -2.0,
    "float64": False,
    "max_attempts": 100_000,
    "prefer_new": True,
    "redraws": 10,
}


MCTS_SPEC = register_method(
    MethodSpec(
        name="mcts",
        factory="glso.search.mcts:make_searcher",
        description="RoboGrammar's MCTS over rule applications (max-Q, AMAF, transpositions, blocking)",
        invalid_policy="reject",
        counts_invalid=False,
        defaults=dict(MCTS_DEFAULTS),
    )
)
GHS_SPEC = register_method(
    MethodSpec(
        name="ghs",
        factory="glso.search.ghs:make_searcher",
        description="RoboGrammar's Graph Heuristic Search (GNN value function over partial designs)",
        invalid_policy="reject",
        counts_invalid=True,
        defaults=dict(GHS_DEFAULTS),
    )
)
GA_SPEC = register_method(
    MethodSpec(
        name="ga",
        factory="glso.search.ga:make_searcher",
        description="NGE-style genetic algorithm on labelled link trees, surrogate-UCB child screening",
        invalid_policy="reject",
        counts_invalid=False,
        defaults=dict(GA_DEFAULTS),
    )
)

__all__ = ["GA_SPEC", "GHS_DEFAULTS", "GHS_SPEC", "MCTS_SPEC"]
