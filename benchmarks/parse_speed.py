"""Grammar reader speed against file size: ``.dot`` parse time for ~1, 10 and 40 MB files, and the share
of a TOML grammar's read time spent in the standard library's ``tomllib``.

The files are generated: many RoboGrammar-style rules (a nonterminal edge replaced by two links and two
joints, every attribute kind used, comments and quoted strings), each rule named apart. Each size is
parsed ``--repeat`` times in this process and the fastest time is kept (the machine may be shared).
The TOML files hold the same rules, written by ``glso.grammar.native.write_native``.

    python benchmarks/parse_speed.py                 # 1, 10, 40 MB
    python benchmarks/parse_speed.py --sizes 1,10    # quicker
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
import tomllib
from pathlib import Path

#: One rule; ``{k}`` makes the names unique. No rule rewrites the start node, so the grammar derives
#: nothing (a warning when read, silenced below); parsing is all that is timed.
RULE = """// rule {k}: a limb joint becomes two links
digraph limb_{k} {{
  subgraph L {{
    parent [require_label="limb_link"]
    child [require_label="limb"]
    parent -> child [id="j{k}", require_label="limb_joint"]
  }}
  subgraph R {{
    node [shape=capsule, radius=0.025, density=3.0]
    parent [label=""]
    upper [length=0.1, color="0.5 0.5 0.5"]
    child [length=0.15, label="limb"]
    parent -> upper [type=hinge, joint_axis="0 0 1", axis_angle="0 1 0 90", offset=1.0, kp=0.01]
    upper -> child [id="j{k}", type=fixed, require_label="", mirror=false] /* kept: same id */
  }}
}}
"""


def make_dot(path: Path, megabytes: float) -> int:
    """Write a ``.dot`` grammar of about ``megabytes`` MB; returns its number of rules."""
    target = int(megabytes * 1e6)
    parts, size, k = [], 0, 0
    while size < target:
        text = RULE.format(k=k)
        parts.append(text)
        size += len(text)
        k += 1
    path.write_text("".join(parts))
    return k


def best_of(repeat: int, fn) -> tuple[float, float]:
    """(wall, CPU) seconds of the fastest of ``repeat`` calls of ``fn``. The CPU time of this process
    is what the parse costs; on a loaded machine the wall time also counts the turns of other jobs."""
    best = (float("inf"), float("inf"))
    for _ in range(repeat):
        start, cpu = time.perf_counter(), time.process_time()
        fn()
        best = min(best, (time.perf_counter() - start, time.process_time() - cpu))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1,10,40", help="File sizes in MB (comma-separated).")
    parser.add_argument("--toml-sizes", default="1,10", help="TOML file sizes in MB.")
    parser.add_argument("--repeat", type=int, default=2, help="Parses per size (fastest kept).")
    parser.add_argument("--json", action="store_true", help="Print the results as JSON.")
    args = parser.parse_args()

    import warnings

    from glso.grammar.dot import read_dot
    from glso.grammar.native import read_native, write_native

    warnings.simplefilter("ignore")  # "no rule applies to the start graph": these rules are not a grammar

    rows = []
    with tempfile.TemporaryDirectory(prefix="glso-parse-") as tmp:
        for mb in (float(x) for x in args.sizes.split(",")):
            path = Path(tmp) / f"g{mb:g}.dot"
            rules = make_dot(path, mb)
            size = path.stat().st_size
            grammar = None

            def parse(path=path):
                nonlocal grammar
                grammar = read_dot(path)

            wall, cpu = best_of(args.repeat, parse)
            assert grammar is not None and len(grammar) == rules
            rows.append({"format": "dot", "mb": size / 1e6, "rules": rules, "s": wall, "cpu_s": cpu})
            print(
                f"dot  {size / 1e6:6.1f} MB {rules:7d} rules {wall:7.2f} s wall {cpu:7.2f} s CPU "
                f"({size / 1e6 / cpu:.2f} MB per CPU second)",
                flush=True,
            )
            path.unlink()
        for mb in (float(x) for x in args.toml_sizes.split(",")):
            dot = Path(tmp) / "source.dot"
            rules = make_dot(dot, mb * 1.1)  # the TOML text of a rule is about 0.9 times its .dot
            path = Path(tmp) / f"g{mb:g}.toml"
            path.write_text(write_native(read_dot(dot)))
            size = path.stat().st_size
            text = path.read_text()
            total = best_of(args.repeat, lambda path=path: read_native(path))[1]
            toml = best_of(args.repeat, lambda text=text: tomllib.loads(text))[1]
            rows.append(
                {"format": "toml", "mb": size / 1e6, "rules": rules, "cpu_s": total, "tomllib_cpu_s": toml}
            )
            print(
                f"toml {size / 1e6:6.1f} MB {rules:7d} rules {total:7.2f} s CPU, of which tomllib "
                f"{toml:.2f} s ({100 * toml / total:.0f}%)",
                flush=True,
            )
    dots = [r for r in rows if r["format"] == "dot"]
    if len(dots) > 1:
        first, last = dots[0], dots[-1]
        ratio = (last["cpu_s"] / first["cpu_s"]) / (last["mb"] / first["mb"])
        print(f"CPU time per MB, largest / smallest file: {ratio:.2f} (1.0 = linear)")
    if args.json:
        meta = {"python": platform.python_version(), "machine": platform.processor() or platform.machine()}
        print(json.dumps({"meta": meta, "rows": rows}))


if __name__ == "__main__":
    sys.exit(main())
