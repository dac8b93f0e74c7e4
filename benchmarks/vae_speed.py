"""VAE training speed: level-scheduled message passing against the plain 20-iteration synchronous GRU.

Trains the default-size model (hidden 450, latent 28, PPN) for a few steps on random grammar designs with
at least 11 links (the dataset filter's size) and reports steps/s and designs/s for

* ``sync``: the original formulation, 20 synchronous GRU iterations over every message;
* ``levels``: one leaves-to-root and one root-to-leaves sweep (same values, see ``glso.model.batching``);
* ``levels + bf16``: the same under CPU bfloat16 autocast.

It also times greedy decoding (designs/s). Usage::

    python benchmarks/vae_speed.py [--hidden 450] [--batch 32] [--steps 5] [--sync-steps 2] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import time

import numpy as np
import torch


def designs(n: int, seed: int, min_links: int = 11):
    from glso.design.encoding import encode_robot, vocabulary_for_grammar
    from glso.design.robot import build_robot
    from glso.grammar.derive import random_derivation
    from glso.grammar.loader import load_grammar
    from glso.model.batching import tree_info
    from glso.model.train import body_labels

    g = load_grammar(None)
    vocab = vocabulary_for_grammar(g)
    rng = random.Random(seed)
    out = []
    while len(out) < n:
        robot = build_robot(random_derivation(g, rng).graph)
        if len(robot.links) >= min_links:
            out.append(tree_info(*encode_robot(robot, vocab)))
    return out, body_labels(vocab)


def time_training(model, trees, batch, steps, mode, bf16) -> dict:
    """Median wall and CPU (process) seconds per optimizer step, batch building included."""
    from glso.model.batching import make_batch
    from glso.model.vae import autocast

    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    contacts = torch.zeros(batch, 16)
    times, cpu = [], []
    for s in range(steps + 1):  # the first step warms up
        idx = [(s * batch + i) % len(trees) for i in range(batch)]
        t0 = time.perf_counter()
        c0 = time.process_time()
        b = make_batch([trees[i] for i in idx])
        with autocast(bf16):
            out = model(b, contacts, gamma=20.0, mode=mode)
        opt.zero_grad()
        out["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 50.0)
        opt.step()
        if s:
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
    t = float(np.median(times))
    c = float(np.median(cpu))
    return {
        "s_per_step": round(t, 4),
        "steps_per_s": round(1 / t, 3),
        "designs_per_s": round(batch / t, 1),
        "cpu_s_per_step": round(c, 4),
        "designs_per_cpu_s": round(batch / c, 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hidden", type=int, default=450)
    ap.add_argument("--latent", type=int, default=28)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--sync-steps", type=int, default=2)
    ap.add_argument("--decode", type=int, default=256, help="prior samples to decode")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    from glso.model.batching import make_batch
    from glso.model.vae import GraphVAE, VAEConfig

    trees, body = designs(4 * args.batch, args.seed)
    torch.manual_seed(args.seed)
    model = GraphVAE(VAEConfig(hidden=args.hidden, latent=args.latent, body_labels=body))
    b = make_batch(trees[: args.batch])
    levels = len(b.enc_levels)
    res = {
        "machine": f"{platform.processor() or platform.machine()}, {torch.get_num_threads()} torch threads",
        "torch": torch.__version__,
        "hidden": args.hidden,
        "latent": args.latent,
        "batch": args.batch,
        "mean_links": round(float(np.mean([t.size for t in trees])), 1),
        "encoder_sequential_steps": {"sync": 20, "levels": levels},
    }
    for name, steps, mode, bf16 in (
        ("levels", args.steps, "levels", False),
        ("levels_bf16", args.steps, "levels", True),
        ("sync", args.sync_steps, "sync", False),
    ):
        res[name] = time_training(model, trees, args.batch, steps, mode, bf16)
        print(name, res[name], flush=True)
    for name in ("levels", "levels_bf16"):
        res[f"speedup_{name}"] = round(res["sync"]["s_per_step"] / res[name]["s_per_step"], 2)
        res[f"cpu_speedup_{name}"] = round(res["sync"]["cpu_s_per_step"] / res[name]["cpu_s_per_step"], 2)
    z = torch.randn(args.decode, args.latent, generator=torch.Generator().manual_seed(args.seed))
    model.eval()
    t0 = time.perf_counter()
    decoded = model.decode(z)
    dt = time.perf_counter() - t0
    res["greedy_decode"] = {
        "designs_per_s": round(args.decode / dt, 1),
        "mean_links": round(float(np.mean([len(p) for p, _ in decoded])), 1),
        "note": "untrained model",
    }
    text = json.dumps(res, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
