"""Tree tensorisation for the graph VAE: level schedules for exact message passing, and DFS traces.

A tree is a pair of integer arrays ``(parents, labels)``: node 0 is the root (``parents[0] == -1``) and every
other node's parent has a smaller index (the breadth-first link order of a built robot, or any
topological order). The children of a node are taken in increasing index order; that is the sibling order
the decoder learns.

Messages live on directed tree edges: for every non-root node ``c`` with parent ``p`` there is an *up*
message ``c -> p`` and a *down* message ``p -> c``. On a tree, GLSO's synchronous GRU iterations reach a
fixed point after (diameter) iterations, and every message at the fixed point is a function of the
messages flowing into its source from the far side only. So every message can be computed exactly once:

* up messages in order of the height of their source (leaves first): ``c -> p`` needs the up messages of
  ``c``'s children;
* then down messages in order of the depth of their head: ``p -> c`` needs ``p``'s own down message and the
  up messages of ``c``'s siblings.

The decoder's teacher-forced pass uses the same two sweeps with a *causal* neighbourhood: during a
depth-first walk, when the walk goes down from ``p`` to its ``j``-th child only the earlier siblings have
reported back, so ``p -> c_j`` sees ``p``'s down message and the up messages of ``c_0 .. c_{j-1}``. That is
exactly the message the original computes step by step along the DFS trace (``dfs_trace``), with far fewer
sequential steps.

Message ids are assigned in computation order, so each level is a contiguous id range whose inputs all have
smaller ids.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

__all__ = [
    "Level",
    "TreeBatch",
    "TreeInfo",
    "canonical_sibling_order",
    "dfs_trace",
    "make_batch",
    "tree_info",
]


@dataclass(frozen=True, slots=True)
class TreeInfo:
    """Per-tree arrays, computed once per design and reused by every batch that contains it."""

    parents: np.ndarray  # (n,) int64, -1 for the root
    labels: np.ndarray  # (n,) int64
    depth: np.ndarray  # (n,) root 0
    height: np.ndarray  # (n,) leaves 0
    rank: np.ndarray  # (n,) position among the parent's children, -1 for the root
    n_children: np.ndarray  # (n,)

    @property
    def size(self) -> int:
        return len(self.parents)


def canonical_sibling_order(
    parents: Sequence[int] | np.ndarray, labels: Sequence[int] | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The same tree renumbered breadth-first with every node's children in canonical order.

    A built robot lists siblings in the order the derivation happened to create them, so one unordered
    tree comes with many sibling orders; the encoder is invariant to them (it sums messages), so a decoder
    trained on them has to guess which child comes first. Here children are sorted by the key
    ``key(v) = (label(v), sorted keys of v's children)`` compared lexicographically: a fixed total order on
    labelled unordered subtrees, so every sibling order of a tree maps to the same ordered tree. The root
    stays node 0; the result is a valid input for ``tree_info``.
    """
    p = np.asarray(parents, dtype=np.int64).reshape(-1)
    lab = np.asarray(labels, dtype=np.int64).reshape(-1)
    n = len(p)
    children: list[list[int]] = [[] for _ in range(n)]
    for i in range(1, n):
        children[int(p[i])].append(i)
    keys: list[tuple] = [()] * n
    for v in range(n - 1, -1, -1):  # every child has a larger index than its parent
        children[v].sort(key=keys.__getitem__)
        keys[v] = (int(lab[v]), tuple(keys[c] for c in children[v]))
    order = [0]
    new_parent = [-1]
    head = 0
    while head < len(order):
        v = order[head]
        for c in children[v]:
            order.append(c)
            new_parent.append(head)
        head += 1
    return np.asarray(new_parent, dtype=np.int64), lab[np.asarray(order, dtype=np.int64)]


def tree_info(parents: Sequence[int] | np.ndarray, labels: Sequence[int] | np.ndarray) -> TreeInfo:
    """Validate a tree and precompute its depth, height and sibling ranks."""
    p = np.asarray(parents, dtype=np.int64).reshape(-1)
    lab = np.asarray(labels, dtype=np.int64).reshape(-1)
    n = len(p)
    if n == 0 or len(lab) != n:
        raise ValueError("a tree needs at least one node and one label per node")
    if p[0] != -1:
        raise ValueError("node 0 must be the root (parent -1)")
    if n > 1 and not np.all((p[1:] >= 0) & (p[1:] < np.arange(1, n))):
        raise ValueError("every non-root node's parent must have a smaller index")
    depth = np.zeros(n, dtype=np.int64)
    rank = np.full(n, -1, dtype=np.int64)
    n_children = np.zeros(n, dtype=np.int64)
    for i in range(1, n):
        q = p[i]
        depth[i] = depth[q] + 1
        rank[i] = n_children[q]
        n_children[q] += 1
    height = np.zeros(n, dtype=np.int64)
    for i in range(n - 1, 0, -1):
        q = p[i]
        if height[i] + 1 > height[q]:
            height[q] = height[i] + 1
    return TreeInfo(p, lab, depth, height, rank, n_children)


@dataclass(frozen=True, slots=True)
class Level:
    """One synchronous GRU step: messages ``start .. end-1`` from incoming pairs.

    ``src`` are the source nodes of the messages (the GRU input is their embedding); pair ``k`` adds message
    ``pair_in[k]`` into target ``pair_tgt[k]`` (relative to ``start``).
    """

    start: int
    end: int
    src: torch.Tensor
    pair_tgt: torch.Tensor
    pair_in: torch.Tensor


@dataclass(frozen=True, slots=True)
class TreeBatch:
    """A batch of trees, tensorised for the encoder and the teacher-forced decoder."""

    n_trees: int
    n_nodes: int
    n_messages: int
    labels: torch.Tensor  # (N,)
    tree_of: torch.Tensor  # (N,) which tree each node belongs to
    roots: torch.Tensor  # (B,) global index of each root
    sizes: torch.Tensor  # (B,) node counts
    msg_src: torch.Tensor  # (E,) source node of every message
    # encoder: full neighbourhoods
    enc_levels: tuple[Level, ...]
    readout_node: torch.Tensor  # (R,) nodes whose readout the graph vector needs
    readout_pair_tgt: torch.Tensor  # pairs (readout row, inward message)
    readout_pair_in: torch.Tensor
    leaf: torch.Tensor  # (N,) bool: degree 1 (any label; the body filter is the encoder's)
    # decoder: causal (DFS) neighbourhoods
    dec_levels: tuple[Level, ...]
    down_msg: torch.Tensor  # (N,) down message into each node, -1 for roots
    stop_node: torch.Tensor  # (D,) node of every stop/expand decision (2N - B of them)
    stop_tree: torch.Tensor  # (D,)
    stop_target: torch.Tensor  # (D,) float: 1 = expand, 0 = backtrack
    stop_pair_tgt: torch.Tensor
    stop_pair_in: torch.Tensor
    # synchronous (reference) formulation: every message, full neighbourhoods
    sync_pair_tgt: torch.Tensor
    sync_pair_in: torch.Tensor


def _levels(
    keys: np.ndarray,
    start: int,
    src: np.ndarray,
    pair_tgt: np.ndarray,
    pair_in: np.ndarray,
) -> list[Level]:
    """Split messages ``start .. start+len(keys)-1`` (already sorted by ``keys``) into levels."""
    out: list[Level] = []
    if len(keys) == 0:
        return out
    order = np.argsort(pair_tgt, kind="stable")
    pair_tgt, pair_in = pair_tgt[order], pair_in[order]
    bounds = np.flatnonzero(np.diff(keys)) + 1
    edges = np.concatenate([[0], bounds, [len(keys)]]) + start
    for a, b in itertools.pairwise(edges):
        lo, hi = np.searchsorted(pair_tgt, [a, b])
        out.append(
            Level(
                int(a),
                int(b),
                torch.from_numpy(src[a - start : b - start]),
                torch.from_numpy(pair_tgt[lo:hi] - a),
                torch.from_numpy(pair_in[lo:hi]),
            )
        )
    return out


def make_batch(trees: Sequence[TreeInfo]) -> TreeBatch:
    """Tensorise a list of trees (see the module docstring for the schedules)."""
    sizes = np.array([t.size for t in trees], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    n_nodes = int(sizes.sum())
    n_trees = len(trees)
    parent = np.concatenate(
        [np.where(t.parents >= 0, t.parents + o, -1) for t, o in zip(trees, offsets, strict=False)]
    )
    labels = np.concatenate([t.labels for t in trees])
    depth = np.concatenate([t.depth for t in trees])
    height = np.concatenate([t.height for t in trees])
    rank = np.concatenate([t.rank for t in trees])
    n_children = np.concatenate([t.n_children for t in trees])
    tree_of = np.repeat(np.arange(n_trees), sizes)
    roots = offsets.astype(np.int64)

    nonroot = np.flatnonzero(parent >= 0)
    n_up = len(nonroot)
    # up messages sorted by source height, down messages by head depth
    up_nodes = nonroot[np.argsort(height[nonroot], kind="stable")]
    down_nodes = nonroot[np.argsort(depth[nonroot], kind="stable")]
    up_id = np.full(n_nodes, -1, dtype=np.int64)
    down_id = np.full(n_nodes, -1, dtype=np.int64)
    up_id[up_nodes] = np.arange(n_up)
    down_id[down_nodes] = n_up + np.arange(n_up)
    n_msg = 2 * n_up
    msg_src = np.concatenate([up_nodes, parent[down_nodes]]).astype(np.int64)

    # children lists in index order (== rank order)
    kids: list[list[int]] = [[] for _ in range(n_nodes)]
    for c in nonroot:
        kids[parent[c]].append(int(c))

    # up pairs: up(c) <- up(k) for every child k of c (c non-root)
    ks = nonroot[parent[parent[nonroot]] >= 0]
    up_pt = up_id[parent[ks]]
    up_pi = up_id[ks]

    # down pairs: down(c) <- down(p) if p non-root; full: up(s) for siblings s != c; causal: rank(s) < rank(c)
    cs = ks  # non-root nodes whose parent is not a root
    dpar_t = down_id[cs]
    dpar_i = down_id[parent[cs]]
    full_t, full_i, caus_t, caus_i = [], [], [], []
    for p in range(n_nodes):
        ch = kids[p]
        if len(ch) < 2:
            continue
        for a in ch:
            for b in ch:
                if a != b:
                    full_t.append(down_id[a])
                    full_i.append(up_id[b])
                    if rank[b] < rank[a]:
                        caus_t.append(down_id[a])
                        caus_i.append(up_id[b])
    full_t_a = np.array(full_t, dtype=np.int64)
    full_i_a = np.array(full_i, dtype=np.int64)
    caus_t_a = np.array(caus_t, dtype=np.int64)
    caus_i_a = np.array(caus_i, dtype=np.int64)

    enc_pt = np.concatenate([up_pt, dpar_t, full_t_a])
    enc_pi = np.concatenate([up_pi, dpar_i, full_i_a])
    dec_pt = np.concatenate([up_pt, dpar_t, caus_t_a])
    dec_pi = np.concatenate([up_pi, dpar_i, caus_i_a])

    def schedule(pt: np.ndarray, pi: np.ndarray) -> tuple[Level, ...]:
        up_sel = pt < n_up
        lv = _levels(height[up_nodes], 0, up_nodes, pt[up_sel], pi[up_sel])
        lv += _levels(depth[down_nodes], n_up, parent[down_nodes], pt[~up_sel], pi[~up_sel])
        return tuple(lv)

    # readout: inward messages of every node (up of children, down from parent)
    degree = n_children + (parent >= 0)
    leaf = degree == 1
    ro_node = np.arange(n_nodes, dtype=np.int64)
    ro_t = np.concatenate([parent[nonroot], nonroot])
    ro_i = np.concatenate([up_id[nonroot], down_id[nonroot]])

    # stop decisions: node x with k children has k+1 decisions; decision j sees down(x) and up(c_i), i < j
    stop_node = np.repeat(np.arange(n_nodes), n_children + 1)
    first = np.concatenate([[0], np.cumsum(n_children + 1)[:-1]])
    stop_target = np.ones(len(stop_node), dtype=np.float32)
    stop_target[first + n_children] = 0.0
    st_t, st_i = [], []
    for x in range(n_nodes):
        d0 = first[x]
        for j in range(n_children[x] + 1):
            if down_id[x] >= 0:
                st_t.append(d0 + j)
                st_i.append(down_id[x])
            for i in range(j):
                st_t.append(d0 + j)
                st_i.append(up_id[kids[x][i]])

    def t(a: np.ndarray | list, dtype: torch.dtype = torch.long) -> torch.Tensor:
        return torch.as_tensor(np.asarray(a), dtype=dtype)

    return TreeBatch(
        n_trees=n_trees,
        n_nodes=n_nodes,
        n_messages=n_msg,
        labels=t(labels),
        tree_of=t(tree_of),
        roots=t(roots),
        sizes=t(sizes),
        msg_src=t(msg_src),
        enc_levels=schedule(enc_pt, enc_pi),
        readout_node=t(ro_node),
        readout_pair_tgt=t(ro_t),
        readout_pair_in=t(ro_i),
        leaf=t(leaf, torch.bool),
        dec_levels=schedule(dec_pt, dec_pi),
        down_msg=t(down_id),
        stop_node=t(stop_node),
        stop_tree=t(tree_of[stop_node]),
        stop_target=t(stop_target, torch.float32),
        stop_pair_tgt=t(np.array(st_t, dtype=np.int64)),
        stop_pair_in=t(np.array(st_i, dtype=np.int64)),
        sync_pair_tgt=t(enc_pt),
        sync_pair_in=t(enc_pi),
    )


def dfs_trace(parents: Sequence[int] | np.ndarray) -> list[tuple[int, int, int]]:
    """The original's teacher-forcing trace: ``(x, y, 1)`` goes down from x to child y, ``(y, x, 0)`` comes
    back from child y to x. Children are visited in index order. The final stop at the root is implicit."""
    p = np.asarray(parents, dtype=np.int64)
    kids: list[list[int]] = [[] for _ in range(len(p))]
    for i in range(1, len(p)):
        kids[p[i]].append(i)
    trace: list[tuple[int, int, int]] = []
    stack: list[tuple[int, int]] = [(0, 0)]
    while stack:
        x, j = stack[-1]
        if j < len(kids[x]):
            stack[-1] = (x, j + 1)
            y = kids[x][j]
            trace.append((x, y, 1))
            stack.append((y, 0))
        else:
            stack.pop()
            if stack:
                trace.append((x, stack[-1][0], 0))
    return trace
