"""MCTS (RoboGrammar's TreeSearch): score and AMAF bookkeeping on a hand-built tree, the action filter,
end-to-end runs at smoke fidelity and exact resume, the sequential run bit for bit as stored before
pending evaluations existed, and the virtual loss that pending evaluations put on their paths."""

from __future__ import annotations

import json
import math
import random
from pathlib import Path
from types import SimpleNamespace

import pytest

from glso.control.task import get_task
from glso.records.record import Record
from glso.records.store import Store
from glso.search.base import Pending, SearchContext, SearchError
from glso.search.mcts import MCTSSearcher, Node, Step, TreeSearch
from glso.search.registry import get_method
from glso.search.runner import RunConfig, Runner, describe_candidate
from tests.search.conftest import size_evaluator

#: A sequential MCTS run (real MPPI at smoke fidelity) stored by glso before MCTS had a virtual loss.
REFERENCE = Path(__file__).with_name("mcts_sequential_reference.json")


def test_backpropagation_and_amaf_on_a_hand_built_tree(grammar):
    tree = TreeSearch(grammar)
    for key in ("a", "b"):
        tree.nodes[key] = Node(tree.n_rules)
    # a --0--> b --3--> c (c is not a node)
    tree.backpropagate(["a", "b", "c"], [0, 3], 2.0)
    a, b = tree.nodes["a"], tree.nodes["b"]
    assert (a.visit_count, a.result_sum, a.result_max) == (1, 2.0, 2.0)
    assert a.action_counts[0] == 1 and a.action_maxes[0] == 2.0 and a.action_sums[0] == 2.0
    assert a.amaf_counts[0] == 1 and a.amaf_counts[3] == 1 and a.amaf_maxes[3] == 2.0
    assert b.visit_count == 1 and b.action_counts[3] == 1 and b.amaf_counts[3] == 1 and b.amaf_counts[0] == 0
    # a --1--> d --3--> e --3--> f --0--> g: d, e, f are not nodes; distinct later actions {1, 3, 0}
    tree.backpropagate(["a", "d", "e", "f", "g"], [1, 3, 3, 0], 5.0)
    assert (a.visit_count, a.result_sum, a.result_max) == (2, 7.0, 5.0)
    assert a.action_counts[1] == 1 and a.action_maxes[1] == 5.0
    assert a.amaf_counts[0] == 2 and a.amaf_counts[1] == 1 and a.amaf_counts[3] == 2  # 3 counted once
    assert a.amaf_sums[3] == 7.0 and a.amaf_maxes[0] == 5.0 and a.amaf_maxes[3] == 5.0
    assert b.visit_count == 1  # not on the second path

    # Score: w = sqrt(k / (3N + k)); (1 - w) max(a) + w AMAF_max(a) + sqrt(2 ln N / n_a)
    w = math.sqrt(10.0 / (3 * 2 + 10.0))
    assert tree.score(a, 0) == pytest.approx((1 - w) * 2.0 + w * 5.0 + math.sqrt(2 * math.log(2) / 1))
    assert tree.score(a, 1) == pytest.approx((1 - w) * 5.0 + w * 5.0 + math.sqrt(2 * math.log(2) / 1))
    assert tree.score(a, 2) == math.inf  # never taken
    # Q values are maxima: a worse later result leaves them alone
    tree.backpropagate(["a", "b", "c"], [0, 3], -1.0)
    assert a.action_maxes[0] == 2.0 and a.action_counts[0] == 2 and a.action_sums[0] == 1.0


def test_untried_actions_in_rule_order_then_best_score(grammar):
    tree = TreeSearch(grammar)
    tree.nodes["s"] = Node(tree.n_rules)
    g = grammar.start_graph()
    steps = [Step(rule, g, f"n{rule}") for rule in (2, 5, 7)]
    rng = random.Random(0)
    order = []
    for result in (1.0, 3.0, 2.0):
        step = tree.select("s", steps, rng)
        order.append(step.rule)
        tree.backpropagate(["s", step.key], [step.rule], result)
    assert order == [2, 5, 7]  # +inf for untried actions, ties broken by rule order
    scores = {s.rule: tree.score(tree.nodes["s"], s.rule) for s in steps}
    assert tree.select("s", steps, rng).rule == max(scores, key=scores.get)
    # A state that is not a node chooses uniformly at random
    picks = {tree.select("elsewhere", steps, random.Random(seed)).rule for seed in range(40)}
    assert picks == {2, 5, 7}


def test_actions_skip_blocked_next_states_and_respect_depth(grammar):
    tree = TreeSearch(grammar, max_depth=40)
    g = grammar.start_graph()
    from glso.grammar.hashing import state_hash

    key = state_hash(g)
    steps = tree.actions(g, key, 0)
    assert [s.rule for s in steps] == [0]  # only make_robot applies to the start graph
    tree.nodes[steps[0].key] = Node(tree.n_rules)
    tree.block(steps[0].key)
    assert tree.actions(g, key, 0) == []
    assert tree.n_blocked == 1
    assert TreeSearch(grammar).actions(g, key, 40) == []  # depth limit


def test_selection_expands_one_node_per_iteration(grammar):
    ctx = SearchContext("mcts", get_task("flat"), 0, 10, grammar, {})
    searcher = MCTSSearcher(ctx)
    sizes = []
    for step in range(6):
        candidate = searcher.ask()
        assert candidate.graph.is_terminal() and candidate.rules[0] == 0
        record = SimpleNamespace(valid=True, reward=float(step), reason=None, design_hash="h", step=step)
        searcher.tell(record)  # type: ignore[arg-type]
        sizes.append(len(searcher.tree.nodes))
    assert sizes == [1, 2, 3, 4, 5, 6]
    root = searcher.tree.nodes[next(iter(searcher.tree.nodes))]
    assert root.visit_count == 6 and root.result_max == 5.0


@pytest.mark.parametrize("method", ["mcts", "ga", "ghs"])
def test_a_record_without_its_ask_is_refused(grammar, method):
    searcher = get_method(method).build(SearchContext(method, get_task("flat"), 0, 10, grammar, {}))
    record = SimpleNamespace(valid=True, reward=1.0, reason=None, design_hash="h", step=0, info={})
    with pytest.raises(SearchError, match=f"^{method}: tell\\(\\) without a matching ask\\(\\)$"):
        searcher.tell(record)  # type: ignore[arg-type]
    assert searcher.n_told == 1  # told to the base searcher before it was refused, as before


def test_blocked_leaf_after_max_tries(grammar):
    ctx = SearchContext("mcts", get_task("flat"), 0, 10, grammar, {"max_tries": 3})
    searcher = MCTSSearcher(ctx)
    searcher.ask()
    searcher.tell(SimpleNamespace(valid=True, reward=1.0, reason=None, design_hash="h", step=0))
    # The next iteration expands the root's only child (after make_robot); its rollouts all fail, so
    # it is blocked; the root's only action then leads to a blocked node, so the root has no action,
    # its rollouts end non-terminal and it is blocked too: the search says so instead of looping.
    with pytest.raises(SearchError, match="blocked"):
        for step in range(1, 40):
            searcher.ask()
            searcher.tell(
                SimpleNamespace(valid=False, reward=None, reason="unstable", design_hash="h", step=step)
            )
    assert len(searcher.tree.nodes) == 2 and all(node.blocked for node in searcher.tree.nodes.values())
    assert searcher.blocked_nodes == 2 and searcher.failed_evaluated == 3
    assert searcher.failed_nonterminal >= 3


def test_mcts_end_to_end_smoke(tmp_path):
    spec = get_method("mcts")
    assert spec.counts_invalid is False and spec.invalid_policy == "reject"
    store = Store(tmp_path / "runs.sqlite")
    result = Runner(store, RunConfig("mcts", "flat", 3, seed=1, fidelity="smoke", threads=1)).run()
    assert result.status == "done" and result.n_counted == 3
    assert all(r.valid for r in result.records if r.counted)
    assert all(r.rules is not None and r.rules[0] == 0 for r in result.records)


def test_mcts_resume_replays_the_same_run(tmp_path):
    config = RunConfig("mcts", "flat", 40, seed=3, fidelity="smoke", threads=1)
    whole = Runner(Store(tmp_path / "a.sqlite"), config, evaluator=size_evaluator).run()
    store = Store(tmp_path / "b.sqlite")
    Runner(store, config, evaluator=size_evaluator).run(max_new=17)
    resumed = Runner(store, config, evaluator=size_evaluator).run()
    assert resumed.resumed_from == 17
    assert [r.design_hash for r in resumed.records] == [r.design_hash for r in whole.records]
    assert any(not r.valid for r in whole.records)  # invalid designs were resampled, not counted
    assert all(r.counted == (r.valid and not r.repeat) for r in whole.records)


def test_sequential_mcts_is_the_run_stored_before_pending_evaluations(tmp_path):
    """``--parallel 1`` (and the plain sequential runner): the same key and records, bit for bit, as
    the run stored by glso before MCTS's virtual loss (``made_with`` in the reference); it includes
    an invalid design, so a failed try that continues its iteration is covered."""
    reference = json.loads(REFERENCE.read_text())
    with Store(tmp_path / "m.sqlite") as store:
        runner = Runner(store, RunConfig("mcts", "flat", 12, 4, "smoke", threads=1, parallel=1))
        assert runner.run_spec.key == reference["key"]
        runner.run()
        exported = json.loads(store.export(1, "json"))["evaluations"]
    keep = sorted(reference["records"][0])
    assert [{k: e[k] for k in keep} for e in exported] == reference["records"]
    assert any(not r["valid"] for r in reference["records"])


def searcher_of(grammar, seed: int = 7) -> MCTSSearcher:
    spec = get_method("mcts")
    return spec.build(
        SearchContext("mcts", get_task("flat"), seed, 50, grammar, spec.resolve_options({}), None, 4)
    )


def told(step: int, ask: int, before: int, candidate, grammar, reward: float | None) -> Record:
    """The record of ``candidate`` as a parallel run stores it (``info`` ask and told)."""
    design_json, digest, _ = describe_candidate(candidate, grammar)
    valid = reward is not None
    return Record(
        step, step + 1 if valid else None, None, design_json, digest, reward, valid,
        None if valid else "unstable", 0.0, 1, False, None, valid, 0, 1, {"ask": ask, "told": before},
    )  # fmt: skip


def ask_out(searcher: MCTSSearcher, grammar):
    candidate = searcher.ask()
    searcher.add_pending(candidate, describe_candidate(candidate, grammar)[1])
    return candidate


def tree_state(searcher: MCTSSearcher) -> dict:
    return {
        key: (
            n.visit_count,
            n.result_sum,
            n.result_max,
            tuple(n.action_counts),
            tuple(n.amaf_counts),
            n.blocked,
        )
        for key, n in searcher.tree.nodes.items()
    }


def test_a_pending_path_carries_a_virtual_loss_until_its_tell(grammar):
    searcher = searcher_of(grammar)
    first = ask_out(searcher, grammar)
    root = next(iter(searcher.tree.nodes.values()))
    assert root.visit_count == 1 and root.action_counts[first.rules[0]] == 1  # the virtual loss
    assert root.result_max == -math.inf and root.result_sum == 0.0  # ... with no result
    second = ask_out(searcher, grammar)
    assert second.info["try"] == 1  # a new iteration, not a second try of the awaiting one
    assert len(searcher.tree.nodes) == 2  # its selection went past the awaiting node and expanded one
    assert describe_candidate(first, grammar)[1] != describe_candidate(second, grammar)[1]
    assert root.visit_count == 2
    searcher.tell(told(0, 1, 0, second, grammar, 4.5))
    assert root.visit_count == 2 and root.result_sum == 4.5  # one real visit, one virtual
    searcher.tell(told(1, 0, 0, first, grammar, 4.25))
    assert root.visit_count == 2 and root.result_sum == 8.75 and root.result_max == 4.5
    for node in searcher.tree.nodes.values():  # no virtual visit left anywhere
        assert sum(node.action_counts) == node.visit_count


def test_asks_with_evaluations_pending_spread_over_the_tree(grammar):
    """Four asks before any tell: four different designs on three different first-level paths or
    more (the virtual loss turns each selection away from the pending ones)."""
    searcher = searcher_of(grammar, seed=3)
    out = [ask_out(searcher, grammar) for _ in range(4)]
    assert len({describe_candidate(c, grammar)[1] for c in out}) == 4
    assert len(searcher.tree.nodes) == 4  # one new iteration, one expanded node, per ask
    assert searcher.n_asked == 4 and len(searcher.in_flight) == 4


def test_an_invalid_result_reopens_its_iteration_and_a_resume_replays_the_virtual_losses(grammar):
    """A parallel history (asks and tells interleaved, one result invalid) replayed by ``restore``
    from its records and pending asks gives the same tree and the same next proposal."""
    live = searcher_of(grammar, seed=5)
    a = ask_out(live, grammar)
    b = ask_out(live, grammar)
    records = [told(0, 0, 0, a, grammar, None)]  # invalid: its iteration goes on at a later ask
    live.tell(records[0])
    c = ask_out(live, grammar)
    assert c.info["try"] == 2  # the reopened iteration's second try
    records.append(told(1, 1, 0, b, grammar, 4.75))
    live.tell(records[1])
    d = ask_out(live, grammar)
    pending = [
        (2, c, 1),  # (ask, candidate, records told when it was asked)
        (3, d, 2),
    ]
    fresh = searcher_of(grammar, seed=5)
    fresh.restore(
        records, [Pending(k, cand, describe_candidate(cand, grammar)[1], told=t) for k, cand, t in pending]
    )
    assert tree_state(fresh) == tree_state(live)
    assert describe_candidate(fresh.ask(), grammar)[1] == describe_candidate(live.ask(), grammar)[1]
