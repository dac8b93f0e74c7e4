"""Check that the installed numerical stack matches constraints.txt (the versions committed results
were computed with); exit 1 with one line per mismatch otherwise.

    python benchmarks/check_versions.py [CONSTRAINTS]

A study resumed under other versions still runs, but its later records are not comparable bit for bit
with its earlier ones, so the study scripts (benchmarks/results/*/run.sh) call this first.
"""

from __future__ import annotations

import re
import sys
from importlib import metadata
from pathlib import Path

PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)\s*==\s*([^\s;#]+)\s*$")


def read_pins(path: Path) -> dict[str, str]:
    """``name -> version`` of a constraints file's ``name==version`` lines (comments skipped)."""
    pins = {}
    for number, raw in enumerate(path.read_text().splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        match = PIN.match(line)
        if match is None:
            raise SystemExit(f"{path}:{number}: expected name==version, got {raw.strip()!r}")
        pins[match.group(1)] = match.group(2)
    return pins


def mismatches(pins: dict[str, str], source: str = "constraints.txt") -> list[str]:
    """One message per pinned package that is missing or at another version (a local label such as
    torch's ``+cpu`` is ignored, as pip's ``==`` does)."""
    problems = []
    for name, wanted in pins.items():
        try:
            have = metadata.version(name)
        except metadata.PackageNotFoundError:
            problems.append(f"{name}: not installed ({source} pins {wanted})")
            continue
        if have.split("+", 1)[0] != wanted.split("+", 1)[0]:
            problems.append(f"{name}: {have} installed, {source} pins {wanted}")
    return problems


def main(argv: list[str]) -> int:
    path = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parent.parent / "constraints.txt"
    if not path.is_file():
        print(f"{path}: no such constraints file", file=sys.stderr)
        return 1
    problems = mismatches(read_pins(path), path.name)
    for problem in problems:
        print(problem, file=sys.stderr)
    if problems:
        print(f'install the pinned versions: pip install -c {path.name} -e ".[dev]"', file=sys.stderr)
        return 1
    print(f"{path.name}: all {len(read_pins(path))} pinned packages match")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
