"""Dataset collection speed: where an accepted grammar design's CPU time goes, and whole collections.

Usage:
    python benchmarks/collect_speed.py [--n 200] [--seed 0]          # CPU split of one worker
    python benchmarks/collect_speed.py --profile [--n 100]            # cProfile of the compiled-walk split
    python benchmarks/collect_speed.py --collect [--n 300] [--workers 1 2] [--seed 0]
    python benchmarks/collect_speed.py --load [--designs 500000]      # load time of a synthetic dataset

The split runs ``glso.data.collect.grammar_record``'s work in this process until ``--n`` designs are
accepted, once with each walk: the reference walk (``random_walk_reference``: a new ``Graph`` per
rule), the compact walk (``glso.grammar.walk``, pure Python: ``glso collect``'s walk without numba or
with ``GLSO_JIT=0``) and the compiled walk that ``glso collect`` uses (``glso.grammar.walk_jit``:
the walks up to the next candidate in one numba call; skipped when numba is missing). The same seed
gives the same designs (checked). It reports process CPU time per accepted design in two halves:

* derivation: random walks with the terminal and size filters, then building, encoding and hashing
  the designs that reach the physics (the part the walk implementation changes);
* physics: ``RestSim.evaluate``, split into MuJoCo itself (XML parse and compile, ``MjData``, steps
  and name look-ups: the floor no Python change removes) and its Python (closed-form pre-check, MJCF
  text, contact read-out).

Rates are accepted designs per CPU-second of one core; two workers on two free cores give twice that
(collections scale linearly with ``--workers``), which ``--collect`` measures as wall time. Process
CPU time is robust to other jobs sharing the machine, wall time is not: the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import resource
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import mujoco
    import numpy

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (
        f"{cpu}, {cores} cores, python {platform.python_version()}, numpy {numpy.__version__}, "
        f"mujoco {mujoco.__version__}, load average {load():.1f}"
    )


def load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


class _Clock:
    """Accumulates process CPU time per category; ``wrap`` times a callable into a category."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def add(self, key: str, seconds: float) -> None:
        self.seconds[key] = self.seconds.get(key, 0.0) + seconds

    def wrap(self, key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.add(key, time.process_time() - start)

        return timed


class _TimedMujoco:
    """The ``mujoco`` module as ``glso.data.contacts`` sees it, with its calls timed as MuJoCo
    (``MjData`` on its own, the rest as steps)."""

    def __init__(self, module: Any, clock: _Clock) -> None:
        self._module = module
        for name in ("MjData", "mj_step", "mj_forward", "mj_resetData", "mj_name2id"):
            key = "mujoco data" if name == "MjData" else "mujoco steps"
            setattr(self, name, clock.wrap(key, getattr(module, name)))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._module, name)


WALKS = ("reference walk", "compact walk", "compiled walk")


def _walker(name: str, grammar: Any) -> Callable[[random.Random, int, int], tuple[list[Any], int]]:
    """``search(rng, max_depth, min_links) -> (walks' derivations, walk count)``: the walks up to the
    next one passing the terminal and size filters; the candidate is the last derivation."""
    from glso.design.robot import link_count
    from glso.grammar.derive import Derivation, compiled_walker, random_walk, random_walk_reference

    if name == "compiled walk":
        compiled = compiled_walker(grammar)
        if compiled is None:
            raise RuntimeError("the compiled walk is off (numba missing or GLSO_JIT=0)")

        def search(rng: random.Random, max_depth: int, min_links: int) -> tuple[list[Any], int]:
            found = compiled.search(rng, max_depth, min_links, 10**9)
            return [Derivation(found.rules, found.graph)], 1 + found.nonterminal + found.too_small

        return search
    walk = random_walk_reference if name == "reference walk" else random_walk

    def one_by_one(rng: random.Random, max_depth: int, min_links: int) -> tuple[list[Any], int]:
        walks = 0
        while True:
            derivation = walk(grammar, rng, max_depth)
            walks += 1
            graph = derivation.graph
            if graph.is_terminal() and link_count(graph, min_links) >= min_links:
                return [derivation], walks

    return one_by_one


def split(n: int, seed: int, name: str) -> tuple[dict[str, float], int, list[tuple[int, ...]]]:
    """CPU seconds per category for ``n`` accepted designs, the walk count, and the rule sequences."""
    import mujoco

    from glso.data import contacts
    from glso.data.collect import MIN_LINKS
    from glso.data.contacts import RestSim
    from glso.design.canonical import robot_hash
    from glso.design.encoding import encode_robot, vocabulary_for_grammar
    from glso.design.robot import build_robot
    from glso.grammar.derive import MAX_DEPTH
    from glso.grammar.loader import load_grammar

    grammar = load_grammar(None)
    search = _walker(name, grammar)
    vocab = vocabulary_for_grammar(grammar)
    sim = RestSim()
    clock = _Clock()
    saved = contacts.mujoco, contacts.compile_xml, contacts.clearly_self_colliding
    contacts.mujoco = _TimedMujoco(mujoco, clock)  # type: ignore[assignment]
    contacts.compile_xml = clock.wrap("mujoco compile", contacts.compile_xml)
    contacts.clearly_self_colliding = clock.wrap("precheck", contacts.clearly_self_colliding)
    sim.model_xml = clock.wrap("xml", sim.model_xml)  # type: ignore[method-assign]
    rng = random.Random(seed)
    warm = random.Random(-1)
    for _ in range(5):  # warm-up: compiled patterns, caches
        search(warm, MAX_DEPTH, MIN_LINKS)
    accepted: list[tuple[int, ...]] = []
    walks = 0
    pt = time.process_time
    try:
        while len(accepted) < n:
            a = pt()
            derivations, count = search(rng, MAX_DEPTH, MIN_LINKS)
            walks += count
            derivation = derivations[-1]
            b = pt()
            clock.add("walk", b - a)
            robot = build_robot(derivation.graph)
            a = pt()
            clock.add("build", a - b)
            result = sim.evaluate(robot)
            b = pt()
            clock.add("evaluate", b - a)
            if result.reason is None:
                encode_robot(robot, vocab)
                robot_hash(robot)
                accepted.append(derivation.rules)
                clock.add("build", pt() - b)
    finally:
        contacts.mujoco, contacts.compile_xml, contacts.clearly_self_colliding = saved
    s = clock.seconds
    s["mujoco"] = sum(s.get(f"mujoco {k}", 0.0) for k in ("compile", "data", "steps"))
    s["physics python"] = s["evaluate"] - s["mujoco"]
    return s, walks, accepted


def bench_split(n: int, seed: int, walks_to_run: tuple[str, ...] = WALKS) -> None:
    print(f"CPU split, {n} accepted designs (default grammar, seed {seed}), one process:")
    rows: dict[str, dict[str, float]] = {}
    sequences = {}
    for name in walks_to_run:
        load_before = load()
        try:
            s, walks, sequences[name] = split(n, seed, name)
        except RuntimeError as exc:
            print(f"  {name}: skipped ({exc})")
            continue
        ms = {k: v / n * 1e3 for k, v in s.items()}
        ms["derivation"] = ms["walk"] + ms["build"]
        ms["python rest"] = ms["physics python"] - ms.get("precheck", 0.0) - ms.get("xml", 0.0)
        rows[name] = ms
        total = ms["derivation"] + ms["evaluate"]
        per_walk = ms["walk"] / (walks / n) * 1e3
        print(
            f"  {name}: {walks} walks ({walks / n:.1f} per accepted design), "
            f"load {load_before:.1f}-{load():.1f}\n"
            f"    derivation {ms['derivation']:6.2f} CPU-ms/design = walks {ms['walk']:.2f} "
            f"({per_walk:.0f} us each) + build/encode/hash {ms['build']:.2f}\n"
            f"    physics    {ms['evaluate']:6.2f} CPU-ms/design = MuJoCo {ms['mujoco']:.2f} (XML parse + "
            f"compile {ms.get('mujoco compile', 0.0):.2f}, MjData {ms.get('mujoco data', 0.0):.2f}, "
            f"steps and lookups {ms.get('mujoco steps', 0.0):.2f}) + Python "
            f"{ms['physics python']:.2f} (pre-check {ms.get('precheck', 0.0):.2f}, "
            f"MJCF text {ms.get('xml', 0.0):.2f}, rest {ms['python rest']:.2f})\n"
            f"    total      {total:6.2f} CPU-ms/design = {1e3 / total:5.1f} accepted/s per core, "
            f"{2e3 / total:5.1f}/s on two cores"
        )
    if len({tuple(v) for v in sequences.values()}) > 1:
        raise SystemExit(f"the walks accepted different designs ({', '.join(sequences)}): one is not exact")
    best = [name for name in WALKS if name in rows][-1]
    new = rows[best]
    print(
        f"  the two halves on two cores ({best}): derivation alone {2e3 / new['derivation']:.0f}/s, "
        f"physics alone {2e3 / new['evaluate']:.0f}/s, against MuJoCo's floor {2e3 / new['mujoco']:.0f}/s "
        f"(MuJoCo's calls alone); the goal, 100/s, is 20 CPU-ms per design in all."
    )
    for name in WALKS[:-1]:
        if name in rows and name != best:
            old = rows[name]
            print(
                f"  derivation {old['derivation'] / new['derivation']:.2f}x faster than the {name} "
                f"({old['derivation']:.1f} -> {new['derivation']:.1f} CPU-ms/design)"
            )


def bench_profile(n: int, seed: int) -> None:
    """cProfile of the compiled-walk split: the functions with the most CPU time of their own."""
    import cProfile
    import pstats

    profile = cProfile.Profile()
    profile.runcall(split, n, seed, WALKS[-1])
    print(f"cProfile, {n} accepted designs (compiled walk, seed {seed}); timings inflated by profiling:")
    pstats.Stats(profile).sort_stats("tottime").print_stats(25)


def bench_collect(n: int, workers: list[int], seed: int) -> None:
    from glso.data.collect import CollectSpec, collect

    for w in workers:
        with tempfile.TemporaryDirectory() as tmp:
            load_before = load()
            cpu0 = time.process_time()
            children0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.perf_counter()
            ds = collect(Path(tmp) / "bench.npz", CollectSpec(n=n, seed=seed, workers=w), chunk_size=50)
            elapsed = time.perf_counter() - start
            children = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = time.process_time() - cpu0
            cpu += (children.ru_utime - children0.ru_utime) + (children.ru_stime - children0.ru_stime)
        info = ds.metadata["collection"]
        rate = n / elapsed
        print(
            f"workers {w}: {n} designs in {elapsed:.1f} s wall = {rate:.1f} designs/s "
            f"({info['attempts']} attempts, acceptance {n / info['attempts']:.3f}), load "
            f"{load_before:.1f}-{load():.1f}; CPU {cpu:.1f} s = {cpu / n * 1e3:.1f} CPU-ms/design "
            f"(on {w} free cores: {w * n / cpu:.1f} designs/s)"
        )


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
    parser.add_argument("--n", type=int, default=None, help="accepted designs (split 200, collect 300)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--collect", action="store_true", help="whole collections, wall and CPU time")
    parser.add_argument("--load", action="store_true", help="load time of a synthetic dataset")
    parser.add_argument("--designs", type=int, default=500_000, help="size of the synthetic dataset")
    parser.add_argument("--walks", nargs="+", choices=WALKS, default=list(WALKS), help="the split's walks")
    parser.add_argument("--profile", action="store_true", help="cProfile the compiled-walk split")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    if args.profile:
        bench_profile(args.n or 100, args.seed)
    elif args.load:
        bench_load(args.designs)
    elif args.collect:
        bench_collect(args.n or 300, args.workers, args.seed)
    else:
        bench_split(args.n or 200, args.seed, tuple(args.walks))


if __name__ == "__main__":
    main()
