"""Tree decoder: depth-first generation from the root with a stop/expand head and a label head.

Heads (GLSO's ``jtnn_dec.py``), with z the latent vector and x_i the decoder's own embedding of node
i's label::

    label  q      = softmax(W_o ReLU(W [h; z]))                          h: the message into the new node
    stop   logit  = U_o ReLU(U [ReLU(U_i [x_i; sum_k h_ki]); z])          > 0 means expand

The decoder's GRU has the same update as the encoder's (there W_r has the bias and U_r has none).

Teacher forcing: the original walks each tree's DFS trace step by step. Here the trace's messages and
decisions are computed with the causal level schedule of ``glso.model.batching`` (identical values, a few
sequential steps per batch instead of 2n - 1). Inference (``decode``) walks all trees of a batch in lock
step: at the node on top of its stack each tree either expands (greedy: stop logit >= 0; sampling:
Bernoulli) with the argmax (or sampled) label, or backtracks; backtracking from the root ends the tree.
There is no validity masking, as in the original; ``max_nodes`` caps the tree (expansion is refused once
the cap is reached, so the walk still finishes cleanly).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from glso.model.batching import TreeBatch
from glso.model.config import MAX_NODES
from glso.model.encoder import TreeGRU, run_levels


class TreeDecoder(nn.Module):
    def __init__(self, vocab_size: int, hidden: int, latent: int) -> None:
        super().__init__()
        self.vocab_size = vocab_size
        self.hidden = hidden
        self.latent = latent
        self.embedding = nn.Embedding(vocab_size, hidden)
        self.gru = TreeGRU(hidden, hidden, wr_bias=True, ur_bias=False)
        self.W = nn.Linear(hidden + latent, hidden)
        self.W_o = nn.Linear(hidden, vocab_size)
        self.U_i = nn.Linear(2 * hidden, hidden)
        self.U = nn.Linear(hidden + latent, hidden)
        self.U_o = nn.Linear(hidden, 1)

    def label_logits(self, h: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return self.W_o(torch.relu(self.W(torch.cat([h.to(z.dtype), z], dim=1)))).float()

    def stop_logits(self, x: torch.Tensor, inward: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        u = torch.relu(self.U_i(torch.cat([x, inward.to(x.dtype)], dim=1)))
        return self.U_o(torch.relu(self.U(torch.cat([u, z.to(u.dtype)], dim=1)))).squeeze(1).float()

    def forward(self, batch: TreeBatch, z: torch.Tensor) -> dict[str, torch.Tensor]:
        """Teacher-forced losses (sums divided by the batch size, as the original) and accuracies."""
        B = batch.n_trees
        x = self.embedding(batch.labels)
        messages = run_levels(self.gru, x, batch.dec_levels, batch.n_messages)
        padded = torch.cat([messages.new_zeros(1, self.hidden), messages], dim=0)
        hid = padded[batch.down_msg + 1]  # roots read the zero row
        logits = self.label_logits(hid, z[batch.tree_of])
        label_loss = F.cross_entropy(logits, batch.labels, reduction="sum") / B
        inward = messages.new_zeros(len(batch.stop_node), self.hidden).index_add_(
            0, batch.stop_pair_tgt, messages[batch.stop_pair_in]
        )
        stop = self.stop_logits(x[batch.stop_node], inward, z[batch.stop_tree])
        stop_loss = F.binary_cross_entropy_with_logits(stop, batch.stop_target, reduction="sum") / B
        with torch.no_grad():
            label_acc = (logits.argmax(1) == batch.labels).float().mean()
            stop_acc = ((stop >= 0).float() == batch.stop_target).float().mean()
        return {
            "label_loss": label_loss,
            "stop_loss": stop_loss,
            "label_acc": label_acc,
            "stop_acc": stop_acc,
        }

    @torch.no_grad()
    def decode(
        self,
        z: torch.Tensor,
        *,
        greedy: bool = True,
        max_nodes: int = MAX_NODES,
        generator: torch.Generator | None = None,
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Decode every row of ``z`` into a tree ``(parents, labels)`` in creation (DFS pre-) order."""
        if max_nodes < 1:
            raise ValueError("max_nodes must be at least 1")
        z = z.float()
        B = z.shape[0]
        H = self.hidden
        store = z.new_zeros(max(1, B * 2 * max_nodes), H)
        n_msg = 0
        root_logits = self.label_logits(z.new_zeros(B, H), z)
        root_labels = self._pick(root_logits, greedy, generator)
        labels = [[int(v)] for v in root_labels]
        parents: list[list[int]] = [[-1] for _ in range(B)]
        stacks = [[0] for _ in range(B)]
        # inward[b][node] = list of (sender node, message id)
        inward: list[list[list[tuple[int, int]]]] = [[[]] for _ in range(B)]
        active = list(range(B))
        while active:
            tops = [stacks[b][-1] for b in active]
            lab = torch.tensor([labels[b][t] for b, t in zip(active, tops, strict=False)], dtype=torch.long)
            x = self.embedding(lab)
            pt, pi = [], []
            for r, (b, t) in enumerate(zip(active, tops, strict=False)):
                for _, mid in inward[b][t]:
                    pt.append(r)
                    pi.append(mid)
            pt_t = torch.tensor(pt, dtype=torch.long)
            pi_t = torch.tensor(pi, dtype=torch.long)
            s = store.new_zeros(len(active), H).index_add_(0, pt_t, store[pi_t])
            logit = self.stop_logits(x, s, z[active])
            if greedy:
                expand = (logit >= 0).tolist()
            else:
                expand = torch.bernoulli(torch.sigmoid(logit), generator=generator).bool().tolist()
            rows, g_pt, g_pi = [], [], []
            for r, (b, t) in enumerate(zip(active, tops, strict=False)):
                if expand[r] and len(labels[b]) >= max_nodes:
                    expand[r] = False
                if not expand[r] and t == 0:
                    continue  # backtracking from the root: this tree is finished
                k = len(rows)
                rows.append(r)
                par = parents[b][t]
                for sender, mid in inward[b][t]:
                    if expand[r] or sender != par:
                        g_pt.append(k)
                        g_pi.append(mid)
            still: list[int] = []
            if rows:
                rows_t = torch.tensor(rows, dtype=torch.long)
                new_h = self.gru(
                    x[rows_t],
                    torch.tensor(g_pt, dtype=torch.long),
                    store[torch.tensor(g_pi, dtype=torch.long)],
                )
                exp_rows = [k for k, r in enumerate(rows) if expand[r]]
                child_labels: list[int] = []
                if exp_rows:
                    er = torch.tensor(exp_rows, dtype=torch.long)
                    zb = z[torch.tensor([active[rows[k]] for k in exp_rows], dtype=torch.long)]
                    child_labels = self._pick(self.label_logits(new_h[er], zb), greedy, generator).tolist()
                store[n_msg : n_msg + len(rows)] = new_h
                ci = 0
                for k, r in enumerate(rows):
                    b, t = active[r], tops[r]
                    mid = n_msg + k
                    if expand[r]:
                        child = len(labels[b])
                        labels[b].append(int(child_labels[ci]))
                        ci += 1
                        parents[b].append(t)
                        inward[b].append([(t, mid)])
                        stacks[b].append(child)
                    else:
                        stacks[b].pop()
                        inward[b][parents[b][t]].append((t, mid))
                n_msg += len(rows)
                still = sorted({active[r] for r in rows})
            active = still
        return [
            (np.array(p, dtype=np.int64), np.array(lab_, dtype=np.int64))
            for p, lab_ in zip(parents, labels, strict=False)
        ]

    @staticmethod
    def _pick(logits: torch.Tensor, greedy: bool, generator: torch.Generator | None) -> torch.Tensor:
        if greedy:
            return logits.argmax(1)
        return torch.multinomial(torch.softmax(logits, 1), 1, generator=generator).squeeze(1)
