"""MCTS (RoboGrammar's TreeSearch): score and AMAF bookkeeping on a hand-built tree, the action filter,
end-to-end runs at smoke fidelity and exact resume."""

from __future__ import annotations

import math
import random
from types import SimpleNamespace

import pytest

from glso.control.task import get_task
from glso.records.store import Store
from glso.search.base import SearchContext, SearchError
from glso.search.mcts import MCTSSearcher, Node, Step, TreeSearch
from glso.search.registry import get_method
from glso.search.runner import RunConfig, Runner
from tests.search.conftest import size_evaluator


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
