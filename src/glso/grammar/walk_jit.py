"""The compact random walk compiled with numba, on Python's own random stream.

``CompiledWalker.search`` runs random walks (``glso.grammar.walk.CompactWalker.walk``'s, step for
step) in one numba function until one ends terminal with at least ``min_size`` node instances in
the tree unfolded from its root (the links ``glso.design.robot.build_robot`` would make, counted as
``glso.design.robot.link_count`` counts them), or until a budget of walks is spent. Only that walk
becomes a ``Graph``; the rejected ones are counted.

The random numbers are exactly ``random.Random``'s: the generator's MT19937 state (624 words and
the position, ``Random.getstate()``) is copied into the compiled function, which draws the walk's
only random numbers, ``randrange(len(options))``, as CPython does (``_randbelow_with_getrandbits``:
``k = n.bit_length()``, ``getrandbits(k)`` = the next tempered 32-bit word shifted right by
``32 - k``, redrawn while ``>= n``), and the advanced state is handed back with ``Random.setstate``
after the search. So a stream gives the same walks, and is left in the same state, as the same walks
made one by one through ``CompactWalker`` (tested on many seeds).

The grammar is flattened into integer tables: node ids and edge ids are ``CompactWalker``'s, and the
node ids that rule applications can produce (a common node's attributes updated by a rule) are all
interned before compiling, by a fixed point over (node id, rule, right-hand node); a grammar whose
closure exceeds ``MAX_NODE_IDS`` is left to the Python walk (``compiled_walker`` returns None).

This module imports numba when it is imported; ``glso.grammar.derive.compiled_walker`` imports it
lazily and falls back to the Python walk when numba is missing or fails.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

import numba
import numpy as np

from glso.grammar.graph import Edge, Graph, Node
from glso.grammar.walk import CompactWalker

__all__ = ["MAX_NODE_IDS", "CompiledWalker", "WalkSearch", "build_compiled_walker"]

#: Largest number of distinct (name, attributes) node ids a compiled grammar may have.
MAX_NODE_IDS = 20_000

# MT19937 (Matsumoto and Nishimura 1998) as CPython's _randommodule.c implements it.
_N = 624
_M = 397
_MATRIX_A = 0x9908B0DF
_UPPER = 0x80000000
_LOWER = 0x7FFFFFFF

#: The helpers are compiled into ``_search``; only ``_search`` is cached on disk (numba's cache, in
#: ``__pycache__`` beside this file or numba's user-wide cache directory): a process loads it in
#: ~0.5 CPU-s instead of compiling for ~5-15 CPU-s.
_JIT = {"cache": False, "nogil": True}


@numba.njit(**_JIT)
def _twist(mt: np.ndarray) -> None:
    for kk in range(_N - _M):
        y = (mt[kk] & _UPPER) | (mt[kk + 1] & _LOWER)
        mt[kk] = mt[kk + _M] ^ (y >> 1) ^ (_MATRIX_A if y & 1 else 0)
    for kk in range(_N - _M, _N - 1):
        y = (mt[kk] & _UPPER) | (mt[kk + 1] & _LOWER)
        mt[kk] = mt[kk + (_M - _N)] ^ (y >> 1) ^ (_MATRIX_A if y & 1 else 0)
    y = (mt[_N - 1] & _UPPER) | (mt[0] & _LOWER)
    mt[_N - 1] = mt[_M - 1] ^ (y >> 1) ^ (_MATRIX_A if y & 1 else 0)


@numba.njit(**_JIT)
def _genrand_uint32(mt: np.ndarray, pos: np.ndarray) -> int:
    if pos[0] >= _N:
        _twist(mt)
        pos[0] = 0
    y = mt[pos[0]]
    pos[0] += 1
    y ^= y >> 11
    y ^= (y << 7) & 0x9D2C5680
    y ^= (y << 15) & 0xEFC60000
    y ^= y >> 18
    return y & 0xFFFFFFFF


@numba.njit(**_JIT)
def _randbelow(mt: np.ndarray, pos: np.ndarray, n: int) -> int:
    """``Random.randrange(n)`` for ``1 <= n < 2**32``."""
    k = 0
    while (n >> k) > 0:
        k += 1
    while True:
        r = _genrand_uint32(mt, pos) >> (32 - k)
        if r < n:
            return r


@numba.njit(**_JIT)
def _grow(a: np.ndarray, size: int) -> np.ndarray:
    if a.shape[0] >= size:
        return a
    b = np.empty(max(size, 2 * a.shape[0]), a.dtype)
    b[: a.shape[0]] = a
    return b


@numba.njit(**_JIT)
def _no_dangling(j0, j1, rm0, rm1, backward, elabel, n_edges, et, eh, ea, edge_label) -> bool:
    jt, jh = (j1, j0) if backward else (j0, j1)
    for e in range(n_edges):
        t, h = et[e], eh[e]
        touches = (rm0 and (t == j0 or h == j0)) or (rm1 and (t == j1 or h == j1))
        if touches and not (t == jt and h == jh and (elabel == 0 or edge_label[ea[e]] == elabel)):
            return False
    return True


@numba.njit(**_JIT)
def _first_matches(tables, n_nodes, nodes, n_edges, et, eh, ea, labels, touched, pm0, pm1) -> None:
    """Every pattern's first applicable match (``walk._first_match``): ``pm0[p]`` (-1: none)."""
    node_label, edge_label = tables[0], tables[3]
    p_single, p_label0, p_label1, p_elabel, p_backward, p_rm0, p_rm1 = tables[5:12]
    for j in range(n_nodes):
        labels[j] = node_label[nodes[j]]
        touched[j] = False
    for e in range(n_edges):
        touched[et[e]] = True
        touched[eh[e]] = True
    for p in range(p_single.shape[0]):
        pm0[p] = -1
        pm1[p] = -1
        label0 = p_label0[p]
        if p_single[p]:
            for j in range(n_nodes):
                if (label0 == 0 or labels[j] == label0) and not (p_rm0[p] and touched[j]):
                    pm0[p] = j
                    break
            continue
        label1, elabel, backward = p_label1[p], p_elabel[p], p_backward[p]
        rm0, rm1 = p_rm0[p], p_rm1[p]
        b0, b1 = -1, -1
        for e in range(n_edges):
            t, h = et[e], eh[e]
            if t == h or (elabel != 0 and edge_label[ea[e]] != elabel):
                continue
            if backward:
                t, h = h, t
            if (label0 != 0 and labels[t] != label0) or (label1 != 0 and labels[h] != label1):
                continue
            if b0 >= 0 and (t > b0 or (t == b0 and h >= b1)):
                continue  # not before the best so far
            if (rm0 or rm1) and not _no_dangling(
                t, h, rm0, rm1, backward, elabel, n_edges, et, eh, ea, edge_label
            ):
                continue
            b0, b1 = t, h
        pm0[p] = b0
        pm1[p] = b1


@numba.njit(**_JIT)
def _unfolded_size(node_base, n_nodes, nodes, n_edges, et, eh, limit) -> int:
    """``glso.design.robot.link_count`` of the state (counting stops past ``limit``)."""
    root = -1
    for j in range(n_nodes):
        if node_base[nodes[j]]:
            root = j
            break
    if root < 0:
        first_in = np.full(n_nodes, -1, np.int64)
        for e in range(n_edges):
            if first_in[eh[e]] < 0:
                first_in[eh[e]] = et[e]
        root = 0
        for _ in range(n_edges):
            if first_in[root] < 0:
                break
            root = first_in[root]
    # out-edges by tail, in edge order
    start = np.zeros(n_nodes + 1, np.int64)
    for e in range(n_edges):
        start[et[e] + 1] += 1
    for j in range(n_nodes):
        start[j + 1] += start[j]
    fill = start[:-1].copy()
    heads = np.empty(max(n_edges, 1), np.int64)
    for e in range(n_edges):
        heads[fill[et[e]]] = eh[e]
        fill[et[e]] += 1
    stack = np.empty(16, np.int64)
    stack[0] = root
    top = 1
    count = 0
    while top > 0 and count <= limit:
        count += 1
        top -= 1
        j = stack[top]
        stack = _grow(stack, top + start[j + 1] - start[j])
        for q in range(start[j], start[j + 1]):
            stack[top] = heads[q]
            top += 1
    return count


@numba.njit(cache=True, nogil=True)
def _search(tables, ops, start_nodes, start_edges, mt, pos, max_depth, min_size, budget, out_rules):
    """Walks until one ends terminal with ``>= min_size`` unfolded nodes, at most ``budget`` walks.

    Returns (found, walks, nonterminal, too_small, first rejection (0 none, 1 nonterminal, 2 too
    small), rule count, node count, nodes, edge count, edge tails, heads, ids)."""
    node_open, node_base = tables[1], tables[2]
    edge_open, rule_pattern = tables[4], tables[12]
    (rhs_size, cn_off, cn_lhs, cn_rhs, nn_off, nn_rhs, nn_id, r_lt, r_lh, ce_off, ce_rt, ce_rh) = ops[:12]
    ne_off, ne_rt, ne_rh, ne_id, update = ops[12:]
    n_rules = rule_pattern.shape[0]
    p_elabel, edge_label = tables[8], tables[3]
    cap_n, cap_e = 64, 64
    nodes = np.empty(cap_n, np.int64)
    et, eh, ea = np.empty(cap_e, np.int64), np.empty(cap_e, np.int64), np.empty(cap_e, np.int64)
    nodes2 = np.empty(cap_n, np.int64)
    et2, eh2, ea2 = np.empty(cap_e, np.int64), np.empty(cap_e, np.int64), np.empty(cap_e, np.int64)
    labels = np.empty(cap_n, np.int64)
    touched = np.empty(cap_n, np.bool_)
    to_result = np.empty(cap_n, np.int64)
    moved = np.empty(cap_e, np.int64)
    n_patterns = tables[5].shape[0]
    pm0 = np.empty(n_patterns, np.int64)
    pm1 = np.empty(n_patterns, np.int64)
    options = np.empty(n_rules, np.int64)
    rhs_to_result = np.empty(max(1, rhs_size.max()), np.int64)
    walks = nonterminal = too_small = 0
    first = 0
    n_nodes = n_edges = n_steps = 0
    while walks < budget:
        walks += 1
        n_nodes = start_nodes.shape[0]
        n_edges = start_edges.shape[0]
        nodes = _grow(nodes, n_nodes)
        et, eh, ea = _grow(et, n_edges), _grow(eh, n_edges), _grow(ea, n_edges)
        for j in range(n_nodes):
            nodes[j] = start_nodes[j]
        for e in range(n_edges):
            et[e], eh[e], ea[e] = start_edges[e, 0], start_edges[e, 1], start_edges[e, 2]
        n_steps = 0
        is_open = True
        while n_steps < max_depth:
            is_open = False
            for j in range(n_nodes):
                if node_open[nodes[j]]:
                    is_open = True
                    break
            if not is_open:
                for e in range(n_edges):
                    if edge_open[ea[e]]:
                        is_open = True
                        break
            if not is_open:
                break
            labels, touched = _grow(labels, n_nodes), _grow(touched, n_nodes)
            _first_matches(tables, n_nodes, nodes, n_edges, et, eh, ea, labels, touched, pm0, pm1)
            n_options = 0
            for r in range(n_rules):
                if pm0[rule_pattern[r]] >= 0:
                    options[n_options] = r
                    n_options += 1
            if n_options == 0:
                break
            r = options[_randbelow(mt, pos, n_options)]
            p = rule_pattern[r]
            m0, m1 = pm0[p], pm1[p]
            # apply rule r at (m0[, m1]) as walk.CompactWalker._apply
            n_common_edges = ce_off[r + 1] - ce_off[r]
            need_n = n_nodes + nn_off[r + 1] - nn_off[r]
            need_e = n_edges * (1 + n_common_edges) + ne_off[r + 1] - ne_off[r]
            nodes2, to_result = _grow(nodes2, need_n), _grow(to_result, n_nodes)
            et2, eh2, ea2 = _grow(et2, need_e), _grow(eh2, need_e), _grow(ea2, need_e)
            moved = _grow(moved, n_edges)
            k = 0
            for j in range(n_nodes):
                if j != m0 and j != m1:
                    to_result[j] = k
                    nodes2[k] = nodes[j]
                    k += 1
            for c in range(rhs_size[r]):
                rhs_to_result[c] = -1
            for c in range(cn_off[r], cn_off[r + 1]):
                j = m0 if cn_lhs[c] == 0 else m1
                to_result[j] = k
                rhs_to_result[cn_rhs[c]] = k
                new_id = update[nodes[j], r, cn_rhs[c]]
                if new_id < 0:
                    raise RuntimeError("a common node's update was not interned")
                nodes2[k] = new_id
                k += 1
            for c in range(nn_off[r], nn_off[r + 1]):
                rhs_to_result[nn_rhs[c]] = k
                nodes2[k] = nn_id[c]
                k += 1
            q = 0
            if r_lt[r] >= 0:
                jt = m0 if r_lt[r] == 0 else m1
                jh = m0 if r_lh[r] == 0 else m1
                elabel = p_elabel[p]
                n_moved = 0
                for e in range(n_edges):
                    if et[e] == jt and eh[e] == jh and (elabel == 0 or edge_label[ea[e]] == elabel):
                        moved[n_moved] = ea[e]
                        n_moved += 1
                    else:
                        et2[q], eh2[q], ea2[q] = to_result[et[e]], to_result[eh[e]], ea[e]
                        q += 1
                for c in range(ce_off[r], ce_off[r + 1]):
                    tail, head = rhs_to_result[ce_rt[c]], rhs_to_result[ce_rh[c]]
                    for x in range(n_moved):
                        et2[q], eh2[q], ea2[q] = tail, head, moved[x]
                        q += 1
            else:
                for e in range(n_edges):
                    et2[q], eh2[q], ea2[q] = to_result[et[e]], to_result[eh[e]], ea[e]
                    q += 1
            for c in range(ne_off[r], ne_off[r + 1]):
                et2[q], eh2[q], ea2[q] = rhs_to_result[ne_rt[c]], rhs_to_result[ne_rh[c]], ne_id[c]
                q += 1
            nodes, nodes2 = nodes2, nodes
            et, et2 = et2, et
            eh, eh2 = eh2, eh
            ea, ea2 = ea2, ea
            n_nodes, n_edges = k, q
            out_rules[n_steps] = r
            n_steps += 1
        if n_steps == max_depth:  # the loop ended on its bound: the state is still to be checked
            is_open = False
            for j in range(n_nodes):
                if node_open[nodes[j]]:
                    is_open = True
            for e in range(n_edges):
                if edge_open[ea[e]]:
                    is_open = True
        if is_open:
            nonterminal += 1
            if first == 0:
                first = 1
            continue
        if n_nodes > 0 and _unfolded_size(node_base, n_nodes, nodes, n_edges, et, eh, min_size) < min_size:
            too_small += 1
            if first == 0:
                first = 2
            continue
        return True, walks, nonterminal, too_small, first, n_steps, n_nodes, nodes, n_edges, et, eh, ea
    return False, walks, nonterminal, too_small, first, n_steps, n_nodes, nodes, n_edges, et, eh, ea


@dataclass(frozen=True, slots=True)
class WalkSearch:
    """What ``CompiledWalker.search`` did: the accepted walk (None when the budget ran out), and
    the rejected walks, in two counts and which of the two kinds came first."""

    rules: tuple[int, ...] | None
    graph: Graph | None
    nonterminal: int
    too_small: int
    first_rejection: str | None  # "nonterminal", "too_small" or None


def _i64(values: list[int] | list[bool]) -> np.ndarray:
    return np.asarray(values, dtype=np.int64) if values else np.zeros(0, np.int64)


def _offsets(groups: list[list]) -> np.ndarray:
    return np.cumsum([0] + [len(g) for g in groups]).astype(np.int64)


class CompiledWalker:
    """``CompactWalker``'s walk as integer tables and one numba function (``build_compiled_walker``)."""

    def __init__(self, walker: CompactWalker) -> None:
        self.walker = walker
        label_ids: dict[str, int] = {"": 0}

        def lid(label: str) -> int:
            return label_ids.setdefault(label, len(label_ids))

        n_ids = len(walker.node_name)
        patterns = walker.patterns
        self.tables = (
            _i64([lid(x) for x in walker.node_label]),
            np.array([i in walker.open_nodes for i in range(n_ids)], np.bool_),
            np.array([a.base for a in walker.node_attrs], np.bool_),
            _i64([lid(x) for x in walker.edge_label]),
            np.array([i in walker.open_edges for i in range(len(walker.edge_label))], np.bool_),
            np.array([p.single for p in patterns], np.bool_),
            _i64([lid(p.label0) for p in patterns]),
            _i64([lid(p.label1) for p in patterns]),
            _i64([lid(p.edge_label) for p in patterns]),
            np.array([p.backward for p in patterns], np.bool_),
            np.array([p.remove0 for p in patterns], np.bool_),
            np.array([p.remove1 for p in patterns], np.bool_),
            _i64(walker.pattern_of),
        )
        ops = walker.ops
        update = np.full((n_ids, len(ops), max(1, max(o.rhs_size for o in ops))), -1, np.int64)
        for (node, rule, rhs_i), found in walker._updates.items():
            update[node, rule, rhs_i] = found
        cn = [list(o.common_nodes) for o in ops]
        nn = [list(o.new_nodes) for o in ops]
        ce = [list(o.common_edges) for o in ops]
        ne = [list(o.new_edges) for o in ops]
        self.ops = (
            _i64([o.rhs_size for o in ops]),
            _offsets(cn),
            _i64([lhs_i for g in cn for lhs_i, _ in g]),
            _i64([rhs_i for g in cn for _, rhs_i in g]),
            _offsets(nn),
            _i64([rhs_i for g in nn for rhs_i, _ in g]),
            _i64([x for g in nn for _, x in g]),
            _i64([o.edge[0] if o.edge is not None else -1 for o in ops]),
            _i64([o.edge[1] if o.edge is not None else -1 for o in ops]),
            _offsets(ce),
            _i64([t for g in ce for t, _ in g]),
            _i64([h for g in ce for _, h in g]),
            _offsets(ne),
            _i64([e[0] for g in ne for e in g]),
            _i64([e[1] for g in ne for e in g]),
            _i64([e[3] for g in ne for e in g]),
            update,
        )
        self.start_nodes = _i64(walker.start_nodes)
        self.start_edges = np.array([(t, h, a) for t, h, _, a in walker.start_edges], np.int64).reshape(-1, 3)

    def search(self, rng: random.Random, max_depth: int, min_size: int, budget: int) -> WalkSearch:
        """At most ``budget`` walks (each ``CompactWalker.walk(rng, max_depth)``), until one ends
        terminal with ``link_count >= min_size``; ``rng`` is advanced exactly as those walks do."""
        version, internal, gauss = rng.getstate()
        mt = np.array(internal[:_N], dtype=np.int64)
        pos = np.array([internal[_N]], dtype=np.int64)
        rules = np.empty(max(max_depth, 1), np.int64)
        start = self.start_nodes, self.start_edges
        found, _, nonterminal, too_small, first, n_steps, n_nodes, nodes, n_edges, et, eh, ea = _search(
            self.tables, self.ops, *start, mt, pos, max_depth, min_size, budget, rules
        )
        rng.setstate((version, (*mt.tolist(), int(pos[0])), gauss))
        first_rejection = (None, "nonterminal", "too_small")[first]
        if not found:
            return WalkSearch(None, None, nonterminal, too_small, first_rejection)
        w = self.walker
        triples = zip(et[:n_edges].tolist(), eh[:n_edges].tolist(), ea[:n_edges].tolist(), strict=True)
        graph = Graph(
            [Node(w.node_name[x], w.node_attrs[x]) for x in nodes[:n_nodes].tolist()],
            [Edge(t, h, w.edge_attrs[a]) for t, h, a in triples],
            w.start_name,
        )
        return WalkSearch(tuple(rules[:n_steps].tolist()), graph, nonterminal, too_small, first_rejection)


def build_compiled_walker(walker: CompactWalker) -> CompiledWalker | None:
    """The compiled walker of a compact walker (compiled, or loaded from numba's cache, by a first
    search here), or None when the grammar's node ids do not close within ``MAX_NODE_IDS``."""
    # Intern every node id that an update can produce: a common node matches its pattern node by
    # label alone, so any id carrying the pattern's required label (or any id, without one) can be updated.
    k = 0
    while k < len(walker.node_name):
        label = walker.node_label[k]
        for r, rule in enumerate(walker.rules):
            for lhs_i, rhs_i in rule.common_nodes:
                required = rule.lhs.nodes[lhs_i].attrs.require_label
                if not required or required == label:
                    walker._updated(k, r, rhs_i)
            if len(walker.node_name) > MAX_NODE_IDS:
                return None
        k += 1
    compiled = CompiledWalker(walker)
    compiled.search(random.Random(0), 1, 1, 1)  # compile now (or load the cache), not mid-stream
    return compiled
