"""RoboGrammar's Graph Heuristic Search (docs/baselines.md): a learned value function over partial designs
guides derivations; one design is evaluated per epoch.

Epoch e (``e`` = the number of records told so far):

1. ``eps = eps_end + (eps_start - eps_end) exp(-e / (num_iterations eps_decay))``, i.e. with the
   original's values 0.1 + 0.9 exp(-e / 600). ``num_iterations`` (2000 in the original) only shapes
   this schedule; the run's budget decides when to stop.
2. With probability eps (``eps_sample`` uses the same schedule) one candidate is drawn, else
   ``num_samples`` (16).
3. A candidate is a derivation from the start graph of at most ``depth`` (40) rules: at each step, with
   probability eps a uniformly random applicable rule, else the rule whose next state has the highest
   value V (all next states scored in one padded batch); it stops once the graph is terminal. Attempts
   that dead-end (no rule applies), run out of steps or self-collide at rest (presimulation) are
   discarded and redrawn without an evaluation; their counts are in the candidate's ``info``.
4. The candidate with the highest V is proposed and evaluated once. Deviation (``prefer_new``, on by
   default): glso's runner answers a design already evaluated in the run from its cache without using
   budget, where the original re-simulated it as a new epoch; a greedy GHS would then propose the
   same design over and over without progress. So the highest-V candidate *not yet evaluated* is
   proposed; when every candidate is a repeat the batch is redrawn (up to ``redraws`` = 10 times)
   before the best repeat is proposed.
5. Its reward (``invalid_reward`` = -2.0 when the evaluation is invalid) updates the target table over
   every state of its derivation (start graph, partial graphs, final design):
   ``V_hat[hash] = max(V_hat[hash], reward)``; new states join the replay pool (FIFO, capacity 1e7,
   duplicates filtered by hash).
6. ``opt_iter`` (25) Adam steps (lr 1e-4), each on ``min(|pool|, batch_size = 32)`` pool states drawn
   uniformly without replacement, minimising the MSE between V(state) and V_hat[hash(state)]. The
   DiffPool link and entropy losses are not trained on (as in the original).

The network (``glso.search.ghs_net.ValueNet``) runs in float32 by default, about 1.7x faster on CPU than
the original's float64 (option ``float64`` restores it), and on one torch thread (the original's
setting; also what makes a replayed run bit-identical). Repeats answered from the runner's cache are
trained on like fresh evaluations (the original re-simulated them). Resuming replays the run
(``ReplaySearcher``), retraining the network step by step.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from glso.design.canonical import design_hash
from glso.design.robot import build_robot
from glso.grammar.graph import Graph
from glso.grammar.hashing import state_hash
from glso.grammar.rewrite import Match, TargetIndex, apply_rule, rule_set
from glso.records.record import Record
from glso.sim.model import presimulate

from .base import Candidate, SearchContext, SearchError
from .ghs_net import StateFeatures, StateFeaturizer, ValueNet, collate
from .mcts import ReplaySearcher, layout_key, record_result
from .methods import GHSOptions
from .threads import single_threaded

#: Options of the ``ghs`` method and their defaults (``args_list`` of RoboGrammar's
#: ``heuristic_search_algo_mpc.py``).

_FEATURE_CACHE = 50_000


def epsilon(
    epoch: int, num_iterations: int, start: float = 1.0, end: float = 0.1, decay: float = 0.3
) -> float:
    """The exploration schedule of epoch ``epoch``."""
    return end + (start - end) * math.exp(-epoch / (num_iterations * decay))


class TargetTable:
    """The best-seen target table ``V_hat`` and the replay pool of states (FIFO, no duplicates)."""

    def __init__(self, capacity: int = 10_000_000) -> None:
        self.capacity = int(capacity)
        self.values: dict[str, float] = {}
        self.pool: list[str] = []  # oldest first
        self._in_pool: set[str] = set()

    def update(self, keys: Sequence[str], reward: float) -> list[str]:
        """``V_hat[k] = max(V_hat[k], reward)`` for every key; returns the keys new to the pool."""
        new = []
        for key in keys:
            old = self.values.get(key)
            self.values[key] = reward if old is None else max(old, reward)
            if key not in self._in_pool:
                self._in_pool.add(key)
                self.pool.append(key)
                new.append(key)
                if len(self.pool) > self.capacity:
                    self._in_pool.discard(self.pool.pop(0))
        return new

    def __len__(self) -> int:
        return len(self.pool)


@dataclass
class _Drawn:
    graphs: list[Graph]
    keys: list[str]
    rules: list[int]


class GHSSearcher(ReplaySearcher):
    """Graph Heuristic Search behind the ask/tell interface (options: ``GHSOptions``)."""

    def __init__(self, context: SearchContext) -> None:
        super().__init__(context)
        o = GHSOptions.from_dict(context.options)
        self.o = o
        self.grammar = context.grammar
        self.dtype = torch.float64 if o.float64 else torch.float32
        self.featurizer = StateFeaturizer(context.grammar)
        self._rules = rule_set(context.grammar.rules)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(context.seed))
            self.net = ValueNet(self.featurizer.n_features, o.max_nodes).to(self.dtype)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=o.lr)
        self.targets = TargetTable(o.pool_capacity)
        self._features: dict[str, StateFeatures] = {}  # pool states
        self._cache: dict[str, StateFeatures] = {}  # recently scored states (bounded)
        self._collides: dict[str, bool] = {}
        self.invalid = {"no_action": 0, "step_exceeded": 0, "self_collision": 0}
        self.last_loss: float | None = None
        self._evaluated: set[str] = set()  # design hashes told so far

    # -- the value function ----------------------------------------------------------------------
    def features(self, graph: Graph, key: str) -> StateFeatures:
        f = self._features.get(key) or self._cache.get(key)
        if f is None:
            f = self.featurizer(graph)
            if len(self._cache) >= _FEATURE_CACHE:
                self._cache.clear()
            self._cache[key] = f
        return f

    def values(self, graphs: Sequence[Graph], keys: Sequence[str]) -> np.ndarray:
        """V of a batch of states."""
        x, adj, mask = collate([self.features(g, k) for g, k in zip(graphs, keys, strict=True)], self.dtype)
        with torch.no_grad():
            value, _, _ = self.net(x, adj, mask)
        return value[:, 0].double().numpy()

    # -- drawing candidates ------------------------------------------------------------------------
    def _self_collides(self, graph: Graph, key: str) -> bool:
        hit = self._collides.get(key)
        if hit is None:
            hit = presimulate(build_robot(graph)).self_collision
            self._collides[key] = hit
        return hit

    def _applicable(self, graph: Graph) -> list[tuple[int, Match]]:
        return self._rules.first_applicable_matches(TargetIndex(graph))

    def _draw(self, rng: random.Random, eps: float, memo: dict[Any, Any]) -> _Drawn:
        """One valid candidate (terminal, no self-collision at rest), redrawing invalid attempts.

        ``memo`` caches, for the duration of one ``ask`` (the network is fixed), each state's applicable
        rules and its greedy choice; the draws are the same as without it.
        """
        depth = self.o.depth
        rules_of = self.grammar.rules
        for _ in range(self.o.max_attempts):
            graph = self.grammar.start_graph()
            key = state_hash(graph)
            drawn = _Drawn([graph], [key], [])
            for _ in range(depth):
                if graph.is_terminal():
                    break
                layout = layout_key(graph, key)
                options = memo.get(layout)
                if options is None:
                    options = memo[layout] = self._applicable(graph)
                if not options:
                    break
                if rng.random() < eps:
                    rule, match = options[rng.randrange(len(options))]
                    graph = apply_rule(rules_of[rule], graph, match)
                    key = state_hash(graph)
                else:
                    greedy = memo.get(("greedy", layout))
                    if greedy is None:
                        nexts = [apply_rule(rules_of[r], graph, m) for r, m in options]
                        keys = [state_hash(g) for g in nexts]
                        best = int(np.argmax(self.values(nexts, keys)))
                        greedy = memo[("greedy", layout)] = (options[best][0], nexts[best], keys[best])
                    rule, graph, key = greedy
                drawn.graphs.append(graph)
                drawn.keys.append(key)
                drawn.rules.append(rule)
            if not graph.is_terminal():
                reason = "step_exceeded" if len(drawn.rules) >= depth else "no_action"
                self.invalid[reason] += 1
                continue
            if self._self_collides(graph, drawn.keys[-1]):
                self.invalid["self_collision"] += 1
                continue
            return drawn
        raise SearchError(f"ghs: no valid design in {self.o.max_attempts} attempts")

    def ask(self) -> Candidate:
        epoch = self.n_asked
        rng = self.context.pyrandom(epoch)
        o = self.o
        eps = epsilon(epoch, o.num_iterations, o.eps_start, o.eps_end, o.eps_decay)
        n = 1 if rng.random() < eps else o.num_samples
        redraws = 0
        memo: dict[Any, Any] = {}
        with single_threaded():
            while True:
                drawn = [self._draw(rng, eps, memo) for _ in range(n)]
                predicted = self.values([d.graphs[-1] for d in drawn], [d.keys[-1] for d in drawn])
                if not o.prefer_new:
                    break
                fresh = [design_hash(d.graphs[-1]) not in self._evaluated for d in drawn]
                if any(fresh):
                    predicted = np.where(fresh, predicted, -np.inf)
                    break
                if redraws >= o.redraws:
                    break
                redraws += 1
        best = int(np.argmax(predicted))
        chosen = drawn[best]
        self._remember(chosen)
        info = {
            "epoch": epoch,
            "eps": eps,
            "candidates": n,
            "redraws": redraws,
            "predicted": float(predicted[best]),
            "pool": len(self.targets),
            "loss": self.last_loss,
            **{f"invalid_{k}": v for k, v in self.invalid.items()},
        }
        return Candidate(chosen.graphs[-1], rules=tuple(chosen.rules), info=info)

    # -- learning ----------------------------------------------------------------------------------
    def tell(self, record: Record) -> None:
        step = self.n_told
        drawn = self._recall(record)
        self._evaluated.add(record.design_hash)
        result = record_result(record)
        reward = self.o.invalid_reward if result is None else result
        self.targets.update(drawn.keys, reward)
        for graph, key in zip(drawn.graphs, drawn.keys, strict=True):
            if key not in self._features:
                self._features[key] = self.features(graph, key)
        if len(self._features) > len(self.targets):  # states that left the FIFO pool
            live = set(self.targets.pool)
            for key in [k for k in self._features if k not in live]:
                del self._features[key]
        with single_threaded():
            self._train(self.context.rng(step, stream=2))

    def _train(self, rng: np.random.Generator) -> None:
        pool = self.targets.pool
        size = min(len(pool), self.o.batch_size)
        self.net.train()
        total = 0.0
        for _ in range(self.o.opt_iter):
            picks = rng.choice(len(pool), size=size, replace=False)
            keys = [pool[int(i)] for i in picks]
            x, adj, mask = collate([self._features[k] for k in keys], self.dtype)
            target = torch.as_tensor([self.targets.values[k] for k in keys], dtype=self.dtype)
            value, _, _ = self.net(x, adj, mask)
            loss = torch.mean((value[:, 0] - target) ** 2)
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            total += float(loss.detach())
        self.net.eval()
        self.last_loss = total / max(1, self.o.opt_iter)


def make_searcher(context: SearchContext) -> GHSSearcher:
    return GHSSearcher(context)


__all__ = ["GHSSearcher", "TargetTable", "epsilon", "make_searcher"]
