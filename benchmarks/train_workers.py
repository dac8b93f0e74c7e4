"""Data-parallel VAE training: designs per second with 1 and with W processes sharing each batch.

Runs ``glso.model.train.train`` (the real loop: batching, forward, backward, gradient exchange, clip,
Adam) for the same steps and configuration with ``workers=1`` and ``workers=W`` in one run, on a
dataset file (``--data``) or on random grammar designs with at least 11 links, and prints the median
designs/s of the logged intervals after the first (process start-up excluded) and their ratio.
Usage::

    python benchmarks/train_workers.py [--data FILE] [--hidden 128] [--batch 64] [--steps 400]
        [--workers 2] [--threads 1] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from vae_speed import designs


def measure(data, hidden: int, batch: int, steps: int, workers: int) -> dict:
    from glso.model.batches import TrainConfig
    from glso.model.train import train
    from glso.model.vae import VAEConfig

    rows: list[dict] = []
    cfg = TrainConfig(batch=batch, log_every=max(1, steps // 8), checkpoint_every=10**9)
    with tempfile.TemporaryDirectory() as tmp:
        train(
            data,
            Path(tmp) / "m.pt",
            model_config=VAEConfig(hidden=hidden, latent=28),
            cfg=cfg,
            steps=steps,
            progress=False,
            on_log=rows.append,
            workers=workers,
        )
    rates = [r["designs_per_s"] for r in rows[1:]]
    return {"workers": workers, "designs_per_s": statistics.median(rates), "intervals": len(rates)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="dataset file (glso collect); default: 2,000 random grammar designs")
    ap.add_argument("--hidden", type=int, default=128)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1, help="torch threads per process")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if args.data:
        from glso.model.train import load_training_data

        data = load_training_data(args.data)
    else:
        import numpy as np

        from glso.design.encoding import vocabulary_for_grammar
        from glso.grammar.loader import load_grammar
        from glso.model.train import TrainingData

        trees, _ = designs(2000, seed=0)
        g = load_grammar(None)
        contacts = np.zeros((len(trees), 16), dtype=np.float32)
        data = TrainingData(trees, contacts, vocabulary_for_grammar(g), g.content_hash, path="synthetic")
    one = measure(data, args.hidden, args.batch, args.steps, 1)
    many = measure(data, args.hidden, args.batch, args.steps, args.workers)
    out = {
        "machine": f"{platform.processor() or platform.machine()}, {torch.get_num_threads()} torch thread(s)",
        "hidden": args.hidden,
        "batch": args.batch,
        "steps": args.steps,
        "one": one,
        "many": many,
        "speedup": many["designs_per_s"] / one["designs_per_s"],
    }
    print(f"hidden {args.hidden}, batch {args.batch}, {args.steps} steps, {args.threads} thread(s)/process")
    print(f"  1 process:   {one['designs_per_s']:8.1f} designs/s")
    print(f"  {args.workers} processes: {many['designs_per_s']:8.1f} designs/s  ({out['speedup']:.2f}x)")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
