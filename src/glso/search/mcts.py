"""RoboGrammar's Monte Carlo tree search over rule applications (RoboGrammar's ``mcts.py``).

A state is a (partial) design graph with the rule sequence that derived it; states are keyed by the
order-independent ``state_hash``, so transpositions (one graph reached by different sequences) share a
node. Actions are the rules with an applicable match (each applied at its first match); none are left
once ``max_depth`` rules were applied.

Every node keeps its visit count N, the sum and max of the results backed up through it, per action the
visit count, sum and max, the same three AMAF (all-moves-as-first) statistics per action, and a
``blocked`` flag. One iteration:

1. **selection** -- from the start graph, while the current state is a node and has actions, take the
   action of highest score and step; the walk ends on the first state that is not a node yet (or on a
   node without actions). Actions whose next state is a blocked node are skipped everywhere.
2. **expansion** -- that last state becomes a node (one new node per iteration).
3. **simulation** -- up to ``max_tries`` (1000) rollouts from it: states that are nodes choose by score,
   others uniformly at random, until no action is left. A rollout counts as a success at the first
   valid result (a terminal design that evaluates without self-collision or blow-up). When every try
   fails the new node is blocked and the iteration starts over.
4. **backpropagation** -- for each state of the successful path but the last that is a node: N += 1,
   sum and max updated with the result; the taken action's count/sum/max; and for every distinct action
   taken from that state onwards (the taken one included) the AMAF count/sum/max.

Score of an action a at a node with N visits (k = ``amaf_threshold`` = 10, w = sqrt(k / (3N + k))):
``(1 - w) max(a) + w AMAF_max(a) + sqrt(2 ln N / n_a)`` when a was taken, +inf otherwise; ties go to the
first action in rule order, so untried actions are taken in rule-index order (as Python's ``max`` does
in the original).

Ask/tell: ``ask`` runs selection/expansion (when no iteration is open) and rollouts until one ends on
a terminal graph, and proposes that design. Rollouts that end on a non-terminal graph fail without an
evaluation (RoboGrammar's ``get_result`` returns None for them), and so does a rollout ending on a graph
whose design already came back invalid in this run: presimulation is deterministic, and the runner
answers a repeated design from its cache, so it would fail again. ``tell`` with an invalid result is a
failed try: the next ``ask`` continues the same iteration. A valid result (or a valid repeat answered
from the runner's cache) is backed up and ends the iteration.

With evaluations pending (``--parallel Q``; the parallel MCTS of Chaslot, Winands and van den Herik,
2008, "Parallel Monte-Carlo Tree Search"): an iteration whose design is out is *awaiting*, and the
next ask starts a new iteration (or continues one whose design came back invalid) rather than
rolling out again from the awaiting one's node. Each pending design puts a *virtual loss* on its
path: every node of the path counts one more visit, and the action taken there one more try, with no
result, so the exploration term of that action shrinks and an untried action's score (+inf) becomes
finite (-inf while its only try is pending); the selection of the next ask therefore turns elsewhere.
The virtual loss is removed when the record is told, before its result is backed up, so the tree
after a tell is the tree of the sequential search, and ``--parallel 1`` (no ask while a design is
pending) is RoboGrammar's MCTS unchanged.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from glso.design.canonical import design_hash
from glso.grammar.derive import MAX_DEPTH
from glso.grammar.grammar import Grammar
from glso.grammar.graph import Graph
from glso.grammar.hashing import state_hash
from glso.grammar.rewrite import Match, TargetIndex, apply_rule, rule_set
from glso.records.record import Record

from .base import Candidate, Pending, SearchContext, Searcher, SearchError, ask_index
from .methods import MCTSOptions

#: RoboGrammar's rollout budget per iteration (``MCTSOptions.max_tries``).
MAX_TRIES = MCTSOptions.max_tries
#: RoboGrammar's AMAF threshold k (``MCTSOptions.amaf_threshold``).
AMAF_THRESHOLD = MCTSOptions.amaf_threshold


# ----------------------------------------------------------------------------------------------
# Replay-based restore, shared by the stateful searchers (mcts, ghs, ga)


class ReplaySearcher(Searcher):
    """A searcher whose ``tell`` needs the bookkeeping of the ``ask`` that produced the record.

    ``restore`` therefore replays the run: for every stored record it asks again (``ask`` depends only
    on the state and ``SearchContext.rng/pyrandom(step)``), checks that the replayed candidate is the
    stored design, and tells the record.
    """

    def __init__(self, context: SearchContext) -> None:
        super().__init__(context)
        self._proposals: dict[int, Any] = {}  # the bookkeeping of each ask not told yet, by ask index

    def restore(self, records: Sequence[Record], pending: Sequence[Pending] = ()) -> None:
        """A parallel run's records (``info["told"]``) and its re-issued ``pending`` evaluations are
        replayed in the order things happened: every ask after the tells that preceded it."""

        def replay(step: int, stored: str) -> Candidate:
            candidate = self.ask()
            digest = design_hash(candidate.graph)
            if digest != stored:
                raise SearchError(
                    f"{self.context.method}: cannot resume: step {step} replays design {digest}, "
                    f"the store has {stored} (code or options changed since the run started?)"
                )
            return candidate

        if not pending and not any("told" in record.info for record in records):
            for record in records:
                replay(record.step, record.design_hash)
                self.tell(record)
            return
        asks = [(ask_index(r), int(r.info.get("told", r.step)), r.design_hash, r.step) for r in records]
        asks += [(p.ask, p.told, p.design_hash, -1) for p in pending]
        told = 0
        for _, before, stored, step in sorted(asks):
            while told < before:
                self.tell(records[told])
                told += 1
            candidate = replay(step, stored)
            self.add_pending(candidate, stored)
        for record in records[told:]:
            self.tell(record)

    def _remember(self, proposal: Any) -> None:
        """Keep the bookkeeping of the ask being answered, for the tell of its record."""
        self._proposals[self.n_asked] = proposal

    def _recall(self, record: Record) -> Any:
        """The bookkeeping of the ask that proposed ``record``, which is then told to ``Searcher``; a
        record that no ask proposed is refused."""
        proposal = self._proposals.pop(ask_index(record), None)
        super().tell(record)
        if proposal is None:
            raise SearchError(f"{self.context.method}: tell() without a matching ask()")
        return proposal


def record_result(record: Record) -> float | None:
    """The result a record gives a RoboGrammar-style search: its reward if valid, else None."""
    if record.valid and record.reward is not None and math.isfinite(record.reward):
        return float(record.reward)
    return None


def layout_key(graph: Graph, key: str) -> tuple[str, int]:
    """A cache key for the exact graph (state hash + node and edge order).

    Two graphs with one state hash may list their nodes in different orders, and "first match" depends
    on the order, so transitions are only reused for the very same layout."""
    names = tuple(node.name for node in graph.nodes)
    edges = tuple((edge.tail, edge.head, edge.attrs) for edge in graph.edges)
    return key, hash((names, edges))


# ----------------------------------------------------------------------------------------------
# The tree


@dataclass
class Node:
    """Statistics of one state (see the module docstring). Per-action lists are indexed by rule."""

    n_rules: int
    visit_count: int = 0
    result_sum: float = 0.0
    result_max: float = -math.inf
    blocked: bool = False
    action_counts: list[int] = field(default_factory=list)
    action_sums: list[float] = field(default_factory=list)
    action_maxes: list[float] = field(default_factory=list)
    amaf_counts: list[int] = field(default_factory=list)
    amaf_sums: list[float] = field(default_factory=list)
    amaf_maxes: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        n = self.n_rules
        if not self.action_counts:
            self.action_counts = [0] * n
            self.action_sums = [0.0] * n
            self.action_maxes = [-math.inf] * n
            self.amaf_counts = [0] * n
            self.amaf_sums = [0.0] * n
            self.amaf_maxes = [-math.inf] * n


@dataclass(frozen=True, slots=True)
class Step:
    """One available action: the rule, the graph it yields and that graph's state hash."""

    rule: int
    graph: Graph
    key: str


class TreeSearch:
    """The MCTS tree and its policies over a grammar (no evaluation: see ``MCTSSearcher``)."""

    def __init__(
        self,
        grammar: Grammar,
        max_depth: int = MAX_DEPTH,
        amaf_threshold: float = AMAF_THRESHOLD,
    ) -> None:
        self.grammar = grammar
        self.max_depth = int(max_depth)
        self.amaf_threshold = float(amaf_threshold)
        self.n_rules = len(grammar.rules)
        self.nodes: dict[str, Node] = {}
        self.n_blocked = 0
        self._rules = rule_set(grammar.rules)
        self._steps: dict[tuple[str, int], list[Step]] = {}  # transitions of node states (by layout)

    # -- the environment --------------------------------------------------------------------------
    def _applicable(self, graph: Graph) -> list[tuple[int, Match]]:
        """(rule, first applicable match) of every applicable rule, in rule order."""
        return self._rules.first_applicable_matches(TargetIndex(graph))

    def _step(self, graph: Graph, rule: int, match: Match) -> Step:
        nxt = apply_rule(self.grammar.rules[rule], graph, match)
        return Step(rule, nxt, state_hash(nxt))

    def _all_steps(self, graph: Graph, key: str) -> list[Step]:
        layout = layout_key(graph, key) if key in self.nodes else None
        if layout is not None:
            cached = self._steps.get(layout)
            if cached is not None:
                return cached
        steps = [self._step(graph, rule, match) for rule, match in self._applicable(graph)]
        if layout is not None:
            self._steps[layout] = steps
        return steps

    def actions(self, graph: Graph, key: str, depth: int) -> list[Step]:
        """Available actions of a state after ``depth`` rules, without those leading to blocked nodes."""
        if depth >= self.max_depth:
            return []
        out = []
        for step in self._all_steps(graph, key):
            node = self.nodes.get(step.key)
            if node is None or not node.blocked:
                out.append(step)
        return out

    def _next(self, graph: Graph, key: str, depth: int, rng: random.Random) -> Step | None:
        """The action a rollout takes from a state (None when no action is left)."""
        if key in self.nodes or self.n_blocked:
            steps = self.actions(graph, key, depth)
            return self.select(key, steps, rng) if steps else None
        # Not a node and nothing is blocked: the filter keeps every action, so a uniform choice over the
        # applicable rules is the same draw; only the chosen rule needs applying.
        if depth >= self.max_depth:
            return None
        options = self._applicable(graph)
        if not options:
            return None
        rule, match = options[rng.randrange(len(options))]
        return self._step(graph, rule, match)

    # -- the policy -------------------------------------------------------------------------------
    def score(self, node: Node, rule: int) -> float:
        """RoboGrammar's action score (see the module docstring)."""
        n_a = node.action_counts[rule]
        if n_a == 0:
            return math.inf
        k = self.amaf_threshold
        w = math.sqrt(k / (3.0 * node.visit_count + k))
        explore = math.sqrt(2.0 * math.log(node.visit_count) / n_a)
        return (1.0 - w) * node.action_maxes[rule] + w * node.amaf_maxes[rule] + explore

    def select(self, key: str, steps: list[Step], rng: random.Random) -> Step:
        """The highest-scoring action (first on ties) at a node; a uniform choice elsewhere."""
        node = self.nodes.get(key)
        if node is None:
            return steps[rng.randrange(len(steps))]
        best, best_score = steps[0], self.score(node, steps[0].rule)
        for step in steps[1:]:
            s = self.score(node, step.rule)
            if s > best_score:
                best, best_score = step, s
        return best

    # -- the phases -------------------------------------------------------------------------------
    def selection(self, rng: random.Random) -> tuple[list[Graph], list[str], list[int]]:
        """Selection and expansion: the path (graphs, keys, rules) to the new (or final) node."""
        graph = self.grammar.start_graph()
        graphs, keys, rules = [graph], [state_hash(graph)], []
        while keys[-1] in self.nodes:
            steps = self.actions(graphs[-1], keys[-1], len(rules))
            if not steps:
                break
            step = self.select(keys[-1], steps, rng)
            graphs.append(step.graph)
            keys.append(step.key)
            rules.append(step.rule)
        if keys[-1] not in self.nodes:
            self.nodes[keys[-1]] = Node(self.n_rules)
        return graphs, keys, rules

    def rollout(
        self, graphs: list[Graph], keys: list[str], rules: list[int], rng: random.Random
    ) -> tuple[list[Graph], list[str], list[int]]:
        """Continue a path with the same action choice until no action is left."""
        graphs, keys, rules = list(graphs), list(keys), list(rules)
        while True:
            step = self._next(graphs[-1], keys[-1], len(rules), rng)
            if step is None:
                return graphs, keys, rules
            graphs.append(step.graph)
            keys.append(step.key)
            rules.append(step.rule)

    def backpropagate(self, keys: Sequence[str], rules: Sequence[int], result: float) -> None:
        """Back a result up a path (``keys[i]`` --``rules[i]``--> ``keys[i + 1]``)."""
        for i, key in enumerate(keys[:-1]):
            node = self.nodes.get(key)
            if node is None:
                continue
            node.visit_count += 1
            node.result_sum += result
            node.result_max = max(node.result_max, result)
            a = rules[i]
            node.action_counts[a] += 1
            node.action_sums[a] += result
            node.action_maxes[a] = max(node.action_maxes[a], result)
            for b in set(rules[i:]):
                node.amaf_counts[b] += 1
                node.amaf_sums[b] += result
                node.amaf_maxes[b] = max(node.amaf_maxes[b], result)

    def block(self, key: str) -> None:
        node = self.nodes[key]
        if not node.blocked:
            node.blocked = True
            self.n_blocked += 1


# ----------------------------------------------------------------------------------------------
# The searcher


@dataclass(eq=False)  # compared by identity: an iteration is one object from selection to its end
class _Iteration:
    graphs: list[Graph]
    keys: list[str]
    rules: list[int]
    tries: int = 0


@dataclass(eq=False)
class _Proposal:
    """An ask's bookkeeping until its record is told: the rollout's path, its iteration, and the
    (node key, action) pairs that carry its virtual loss while it is pending."""

    keys: list[str]
    rules: list[int]
    iteration: _Iteration
    virtual: list[tuple[str, int]] = field(default_factory=list)


class MCTSSearcher(ReplaySearcher):
    """RoboGrammar's MCTS behind the ask/tell interface (options: ``MCTSOptions``)."""

    def __init__(self, context: SearchContext) -> None:
        super().__init__(context)
        opts = MCTSOptions.from_dict(context.options)
        self.tree = TreeSearch(context.grammar, opts.max_depth, opts.amaf_threshold)
        self.max_tries = opts.max_tries
        self._iteration: _Iteration | None = None  # the iteration this ask works on
        # Iterations whose design came back invalid while another was asked for: the next asks
        # continue them first (in a sequential search there is at most one, continued at once).
        self._open: list[_Iteration] = []
        # State hashes of terminal graphs whose design came back invalid in this run: the runner answers
        # a repeated design from its cache, so proposing one again can only fail again.
        self._known_invalid: set[str] = set()
        self.iterations = 0  # completed (valid) iterations
        self.blocked_nodes = 0
        self.failed_nonterminal = 0  # rollouts that ended on a non-terminal graph
        self.failed_known_invalid = 0  # rollouts that ended on a graph already known to be invalid
        self.failed_evaluated = 0  # proposed designs that came back invalid

    def ask(self) -> Candidate:
        rng = self.context.pyrandom(self.n_asked)
        while True:
            if self._iteration is None and self._open:
                self._iteration = self._open.pop(0)
            if self._iteration is None:
                graphs, keys, rules = self.tree.selection(rng)
                self._iteration = _Iteration(graphs, keys, rules)
            it = self._iteration
            if it.tries >= self.max_tries:
                self.tree.block(it.keys[-1])
                self.blocked_nodes += 1
                self._iteration = None
                root = self.tree.nodes.get(state_hash(self.context.grammar.start_graph()))
                if root is not None and root.blocked:
                    raise SearchError("mcts: every state is blocked (no valid design can be found)")
                continue
            it.tries += 1
            graphs, keys, rules = self.tree.rollout(it.graphs, it.keys, it.rules, rng)
            final = graphs[-1]
            if not final.is_terminal():
                self.failed_nonterminal += 1
                continue
            if keys[-1] in self._known_invalid:
                self.failed_known_invalid += 1
                continue
            self._remember(_Proposal(keys, rules, it))
            self._iteration = None  # awaiting its result: the next ask works on another iteration
            return Candidate(final, rules=tuple(rules), info=self._info(it))

    def add_pending(self, candidate: Candidate, design_hash: str, ask: int | None = None) -> None:
        """The proposal goes out: its virtual loss on the nodes of its path (module docstring)."""
        index = self.n_asked if ask is None else int(ask)
        proposal = self._proposals.get(index)
        super().add_pending(candidate, design_hash, ask)
        if proposal is None:
            return
        for key, rule in zip(proposal.keys[:-1], proposal.rules, strict=False):
            node = self.tree.nodes.get(key)
            if node is None:
                continue
            node.visit_count += 1
            node.action_counts[rule] += 1
            proposal.virtual.append((key, rule))

    def _remove_virtual_loss(self, proposal: _Proposal) -> None:
        for key, rule in proposal.virtual:
            node = self.tree.nodes[key]
            node.visit_count -= 1
            node.action_counts[rule] -= 1
        proposal.virtual.clear()

    def _info(self, it: _Iteration) -> dict[str, Any]:
        return {
            "iteration": self.iterations,
            "try": it.tries,
            "tree_nodes": len(self.tree.nodes),
            "blocked_nodes": self.blocked_nodes,
            "failed_nonterminal": self.failed_nonterminal,
            "failed_known_invalid": self.failed_known_invalid,
            "failed_evaluated": self.failed_evaluated,
        }

    def tell(self, record: Record) -> None:
        proposed = self._recall(record)
        self._remove_virtual_loss(proposed)
        keys, rules, iteration = proposed.keys, proposed.rules, proposed.iteration
        result = record_result(record)
        if result is None:
            self.failed_evaluated += 1
            self._known_invalid.add(keys[-1])
            if iteration is not self._iteration and iteration not in self._open:
                self._open.append(iteration)  # a failed try: the iteration goes on at the next ask
            return
        self.tree.backpropagate(keys, rules, result)
        self.iterations += 1
        if iteration in self._open:
            self._open.remove(iteration)


def make_searcher(context: SearchContext) -> MCTSSearcher:
    return MCTSSearcher(context)


__all__ = [
    "AMAF_THRESHOLD",
    "MAX_TRIES",
    "MCTSSearcher",
    "Node",
    "ReplaySearcher",
    "Step",
    "TreeSearch",
    "layout_key",
    "make_searcher",
    "record_result",
]
