"""Data-parallel VAE training on one machine: several processes share each batch.

Every rank holds the model and an identical optimizer (rank 0, the training process, sends its
parameters and optimizer state once, at the start). For every update each rank computes the gradient of
its contiguous share of the batch with its loss scaled by share / batch size; one gloo all-reduce sums the
shares, and every rank then clips and steps the same gradient, so the parameters stay identical. Every
loss term is a mean over the batch's trees, so the sum is the gradient one process computes on the whole
batch, up to floating-point summation order. The latent noise of update ``s`` is drawn for the whole batch
from the generator of ``(seed, s)`` and split the same way, so the trajectory does not depend on the number
of processes (beyond rounding) and a run may be resumed with another number. Rank 0 re-broadcasts its
parameters every ``RESYNC_EVERY`` updates, a guard against any drift between ranks.

The all-reduced vector also carries the share-weighted statistics (accuracies are per-node means within a
share, so their combination is approximate when shares differ in size) and rank 0's "another update
follows" flag, so one collective per update is all the ranks exchange.

Workers are started with ``spawn`` and receive the (sibling-ordered) training trees once. They stop when
the flag says so, and after ``TIMEOUT_S`` of silence if rank 0 dies.
"""

from __future__ import annotations

import shutil
import signal
import tempfile
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from glso.model.batches import STAT_KEYS, TrainConfig, batch_indices, batch_losses
from glso.model.batching import TreeInfo
from glso.model.checkpoint import ModelError
from glso.model.vae import GraphVAE, VAEConfig

#: How long a worker waits for rank 0 in a collective before it gives up (a killed trainer).
TIMEOUT_S = 120.0
#: Rank 0 re-broadcasts its parameters after every this many updates.
RESYNC_EVERY = 1000


def shard_bounds(n: int, world: int) -> list[tuple[int, int]]:
    """Contiguous shares of ``n`` items over ``world`` ranks, sizes differing by at most one."""
    base, extra = divmod(n, world)
    bounds, lo = [], 0
    for r in range(world):
        hi = lo + base + (1 if r < extra else 0)
        bounds.append((lo, hi))
        lo = hi
    return bounds


def step_generator(seed: int, step: int) -> torch.Generator:
    """The generator of update ``step``'s latent noise."""
    return torch.Generator().manual_seed(seed * 1_000_003 + step)


def step_noise(seed: int, step: int, n: int, latent: int) -> torch.Tensor:
    """The latent noise of update ``step`` for a batch of ``n`` trees (the single-process draw)."""
    return torch.randn((n, latent), generator=step_generator(seed, step))


def share_gradient(
    model: GraphVAE,
    trees: list[TreeInfo],
    contacts: torch.Tensor | None,
    idx: np.ndarray,
    step: int,
    train_cfg: TrainConfig,
    rank: int,
    world: int,
    flag: float = 0.0,
) -> torch.Tensor:
    """[gradient of this rank's share (scaled by share / batch), share-weighted statistics, ``flag``] as one
    vector (the layout of the all-reduce)."""
    params = list(model.parameters())
    for p in params:
        p.grad = None
    lo, hi = shard_bounds(len(idx), world)[rank]
    stats = torch.zeros(len(STAT_KEYS))
    if hi > lo:
        eps = step_noise(train_cfg.seed, step, len(idx), model.config.latent)[lo:hi]
        res = batch_losses(model, trees, contacts, idx[lo:hi], step, train_cfg, eps=eps)
        weight = (hi - lo) / len(idx)
        (res["loss"] * weight).backward()
        stats = torch.tensor([float(res[k].detach()) * weight for k in STAT_KEYS])
    grads = [p.grad.reshape(-1) if p.grad is not None else torch.zeros(p.numel()) for p in params]
    return torch.cat([*(g.float() for g in grads), stats, torch.tensor([flag])])


def _apply_update(
    model: GraphVAE, optimizer: torch.optim.Optimizer, vec: torch.Tensor, lr: float, clip: float
) -> int:
    """Write the summed gradient into ``.grad``, clip and step; returns where the gradient ends in ``vec``."""
    offset = 0
    for p in model.parameters():
        n = p.numel()
        p.grad = vec[offset : offset + n].view_as(p).to(p.dtype)  # a view: vec is this update's own
        offset += n
    for g in optimizer.param_groups:
        g["lr"] = lr
    torch.nn.utils.clip_grad_norm_(model.parameters(), clip)
    optimizer.step()
    return offset


def _resync(model: GraphVAE) -> None:
    flat = torch.nn.utils.parameters_to_vector(model.parameters()).detach().clone()
    dist.broadcast(flat, 0)
    torch.nn.utils.vector_to_parameters(flat, model.parameters())


def _worker(rank: int, world: int, store: str, payload: dict[str, Any], threads: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a terminal's Ctrl-C is rank 0's to handle
    torch.set_num_threads(threads)
    dist.init_process_group(
        "gloo",
        store=dist.FileStore(store, world),
        rank=rank,
        world_size=world,
        timeout=timedelta(seconds=TIMEOUT_S),
    )
    try:
        model = GraphVAE(VAEConfig.from_dict(payload["config"]))
        model.load_state_dict(payload["model"])
        model.train()
        cfg = TrainConfig.from_dict(payload["train"])
        optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr_at(payload["step"]))
        optimizer.load_state_dict(payload["optimizer"])
        trees, contacts, train_idx = payload["trees"], payload["contacts"], payload["train_idx"]
        step, more = int(payload["step"]), True
        while more:
            idx = batch_indices(train_idx, step, cfg)
            vec = share_gradient(model, trees, contacts, idx, step, cfg, rank, world)
            dist.all_reduce(vec)
            _apply_update(model, optimizer, vec, cfg.lr_at(step), cfg.clip)
            more = bool(vec[-1] > 0.5)
            step += 1
            if more and step % payload["resync_every"] == 0:
                _resync(model)
    except RuntimeError:
        # rank 0 went away (interrupted, killed or failed): it reports; this worker just stops
        pass
    finally:
        dist.destroy_process_group()


class GradientGroup:
    """Rank 0's handle on ``world - 1`` workers that mirror its model and optimizer.

    Create it just before the first update; then, per update, ``update`` replaces
    ``backward`` + clip + ``optimizer.step``.
    """

    def __init__(
        self,
        world: int,
        model: GraphVAE,
        optimizer: torch.optim.Optimizer,
        step: int,
        trees: list[TreeInfo],
        contacts: torch.Tensor | None,
        train_idx: np.ndarray,
        train_cfg: TrainConfig,
    ) -> None:
        if world < 2:
            raise ModelError(f"workers: a gradient group needs at least 2 processes, got {world}")
        if dist.is_initialized():
            raise ModelError("workers: a torch.distributed process group is already running in this process")
        self.world = world
        self.model = model
        self.optimizer = optimizer
        self.trees = trees
        self.contacts = contacts
        self.cfg = train_cfg
        self._tmp = Path(tempfile.mkdtemp(prefix="glso-train-"))
        store = str(self._tmp / "store")
        payload = {
            "config": model.config.to_dict(),
            "model": model.state_dict(),
            "optimizer": optimizer.state_dict(),
            "step": step,
            "train": train_cfg.to_dict(),
            "trees": trees,
            "contacts": contacts,
            "train_idx": train_idx,
            "resync_every": RESYNC_EVERY,
        }
        self._resync_every = RESYNC_EVERY
        ctx = mp.get_context("spawn")
        threads = torch.get_num_threads()
        self._procs = [
            ctx.Process(target=_worker, args=(r, world, store, payload, threads), daemon=True)
            for r in range(1, world)
        ]
        try:
            for p in self._procs:
                p.start()
            dist.init_process_group(
                "gloo",
                store=dist.FileStore(store, world),
                rank=0,
                world_size=world,
                timeout=timedelta(seconds=TIMEOUT_S),
            )
        except BaseException:  # interrupted or failed while starting: leave no worker behind
            for p in self._procs:
                if p.is_alive():
                    p.kill()
                    p.join(timeout=10)
            shutil.rmtree(self._tmp, ignore_errors=True)
            raise
        self._open = True

    def update(self, step: int, idx: np.ndarray, more: bool) -> dict[str, float]:
        """Update ``step`` on batch ``idx`` on every rank; ``more``: another update follows (else the
        workers stop). Returns the update's statistics."""
        vec = share_gradient(
            self.model, self.trees, self.contacts, idx, step, self.cfg, 0, self.world, float(more)
        )
        dist.all_reduce(vec)
        offset = _apply_update(self.model, self.optimizer, vec, self.cfg.lr_at(step), self.cfg.clip)
        if more and (step + 1) % self._resync_every == 0:
            _resync(self.model)
        if not more:
            self.close()
        return dict(zip(STAT_KEYS, vec[offset:-1].tolist(), strict=True))

    def close(self, graceful: bool = True) -> None:
        """Wait for the workers (they stop after the update flagged as the last) or, after an error,
        terminate them."""
        if not self._open:
            return
        self._open = False
        try:
            dist.destroy_process_group()
        finally:
            for p in self._procs:
                if not graceful:
                    p.terminate()
                p.join(timeout=30)
                if p.is_alive():
                    p.kill()
            shutil.rmtree(self._tmp, ignore_errors=True)
