"""Random derivations + robot builds per second on one core (issue: design space; goal >= 1,000/s).

Usage: python benchmarks/derive_speed.py [--grammar FILE] [--seconds S] [--seed N] [--reference]

Each unit of work is one random terminal design (uniform rule choice among applicable rules, first
match, depth <= 40, restarts included) followed by a mass-normalised robot build. ``--reference``
runs the walks through ``random_walk_reference`` (a new ``Graph`` per rule) instead of the compact walk.
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import time

from glso.design.robot import build_robot
from glso.grammar import derive
from glso.grammar.derive import random_derivation
from glso.grammar.loader import load_grammar


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grammar", default=None, help="grammar file (default: shipped grammar)")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reference", action="store_true", help="the reference walk")
    args = parser.parse_args()
    if args.reference:
        derive.random_walk = derive.random_walk_reference  # what random_derivation calls
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    grammar = load_grammar(args.grammar)
    rng = random.Random(args.seed)
    for _ in range(50):  # warm-up (pattern compilation, caches)
        build_robot(random_derivation(grammar, rng).graph)
    count = links = rules = 0
    start = time.perf_counter()
    while (elapsed := time.perf_counter() - start) < args.seconds:
        d = random_derivation(grammar, rng)
        robot = build_robot(d.graph)
        count += 1
        links += len(robot.links)
        rules += len(d.rules)
    walk = "reference" if args.reference or derive.compact_walker(grammar) is None else "compact"
    print(f"grammar: {grammar.name} ({len(grammar.rules)} rules), {walk} walk")
    print(f"machine: {platform.machine()} {platform.processor() or ''} python {platform.python_version()}")
    print(f"designs: {count} in {elapsed:.2f} s on one core")
    print(f"mean links per design: {links / count:.1f}, mean rules per design: {rules / count:.1f}")
    print(f"derivations + builds per second: {count / elapsed:.0f}")


if __name__ == "__main__":
    main()
