"""Dataset collection speed (issue 4): accepted grammar designs per second with 1 and 2 workers.

Usage:
    python benchmarks/collect_speed.py [--n 300] [--workers 1 2] [--seed 0]
    python benchmarks/collect_speed.py --profile [--n 100]     # where one worker's time goes
    python benchmarks/collect_speed.py --load [--designs 500000]  # load time of a synthetic dataset

Goal: 500,000 designs in <= 30 min on 2 cores, i.e. >= ~280 accepted designs/s.
Each run is a complete ``glso.data.collect.collect`` (workers as processes when > 1, their start-up
included) into a temporary file. Run it on an otherwise idle machine: the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import tempfile
import time
from pathlib import Path


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return f"{cpu}, {cores} cores, python {platform.python_version()}, load average {load:.1f}"


def bench_collect(n: int, workers: list[int], seed: int) -> None:
    from glso.data.collect import CollectSpec, collect

    for w in workers:
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            ds = collect(Path(tmp) / "bench.npz", CollectSpec(n=n, seed=seed, workers=w), chunk_size=50)
            elapsed = time.perf_counter() - start
        info = ds.metadata["collection"]
        rate = n / elapsed
        print(
            f"workers {w}: {n} designs in {elapsed:.1f} s = {rate:.1f} designs/s "
            f"({info['attempts']} attempts, acceptance {n / info['attempts']:.3f}); "
            f"500k would take {500_000 / rate / 60:.0f} min"
        )
        print(f"  rejections: {info['rejections']}")


def bench_profile(n: int, seed: int) -> None:
    """One worker's time split: derivation (+ build), closed-form check, MuJoCo (XML, compile, steps)."""
    from glso.data.contacts import RestSim, clearly_self_colliding
    from glso.design.robot import build_robot
    from glso.grammar.derive import random_walk
    from glso.grammar.loader import load_grammar

    grammar = load_grammar(None)
    sim = RestSim()
    rng = random.Random(seed)
    t = {"derive+build": 0.0, "precheck": 0.0, "mujoco": 0.0}
    walks = sims = accepted = 0
    start = time.perf_counter()
    while accepted < n:
        a = time.perf_counter()
        d = random_walk(grammar, rng)
        walks += 1
        if not d.graph.is_terminal():
            t["derive+build"] += time.perf_counter() - a
            continue
        robot = build_robot(d.graph)
        b = time.perf_counter()
        t["derive+build"] += b - a
        if len(robot.links) < 11:
            continue
        collides = clearly_self_colliding(robot)
        c = time.perf_counter()
        t["precheck"] += c - b
        if collides:
            continue
        sims += 1
        result = sim.evaluate(robot)  # repeats the pre-check (cheap) then runs MuJoCo
        t["mujoco"] += time.perf_counter() - c
        accepted += result.reason is None
    total = time.perf_counter() - start
    rate = accepted / total
    print(f"{accepted} accepted from {walks} walks ({sims} settled) in {total:.1f} s: {rate:.1f}/s")
    for k, v in t.items():
        print(f"  {k:13s} {v:7.2f} s  {v / total:6.1%}  {v / accepted * 1e3:7.2f} ms per accepted design")


def bench_load(designs: int) -> None:
    import numpy as np

    from glso.data.store import Dataset, load_dataset, save_dataset
    from glso.design.encoding import vocabulary_for_grammar
    from glso.grammar.loader import load_grammar

    vocab = vocabulary_for_grammar(load_grammar(None))
    rng = np.random.default_rng(0)
    sizes = rng.integers(11, 30, designs)  # links per design (grammar data: mean ~15)
    offsets = np.zeros(designs + 1, np.int64)
    np.cumsum(sizes, out=offsets[1:])
    m = int(offsets[-1])
    local = np.arange(m) - np.repeat(offsets[:-1], sizes)
    parents = np.where(local == 0, -1, (rng.random(m) * local).astype(np.int64)).astype(np.int16)
    labels = rng.integers(0, vocab.size, m).astype(np.int16)
    rule_sizes = rng.integers(11, 40, designs)
    rule_offsets = np.zeros(designs + 1, np.int64)
    np.cumsum(rule_sizes, out=rule_offsets[1:])
    rules = rng.integers(0, 20, int(rule_offsets[-1])).astype(np.int16)
    hashes = rng.integers(0, 2**63, designs).astype(np.uint64)
    contacts = rng.random((designs, 16), dtype=np.float32)
    meta = {"kind": "grammar", "vocabulary": vocab.to_dict()}
    ds = Dataset(offsets, parents, labels, rule_offsets, rules, hashes, contacts, meta)
    with tempfile.TemporaryDirectory() as tmp:
        path = save_dataset(ds, Path(tmp) / "synthetic.npz")
        print(f"synthetic dataset: {designs} designs, {m} links, {path.stat().st_size / 1e6:.0f} MB")
        for k in range(3):
            start = time.perf_counter()
            loaded = load_dataset(path)
            print(f"  load {k + 1} (validated): {time.perf_counter() - start:.2f} s, {len(loaded)} designs")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=300, help="designs per measurement")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--profile", action="store_true", help="time split of one worker")
    parser.add_argument("--load", action="store_true", help="load time of a synthetic dataset")
    parser.add_argument("--designs", type=int, default=500_000, help="size of the synthetic dataset")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    if args.load:
        bench_load(args.designs)
    elif args.profile:
        bench_profile(args.n, args.seed)
    else:
        bench_collect(args.n, args.workers, args.seed)


if __name__ == "__main__":
    main()
