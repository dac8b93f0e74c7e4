"""Write the second database's results into this folder's README, between the markers
``<!-- second-db:start -->`` and ``<!-- second-db:end -->``: per task the report's tables (best so
far, best designs scored again, head to head; from ``report/report.md``), the per-run table of
``summarize.py`` and the last two lines of ``glso study --status`` (run from the repository root,
after ``publish.sh``).

Usage: python benchmarks/results/baselines-fast/readme_section.py [--when "at the end of session 8"]
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

D = Path("benchmarks/results/baselines-fast")
TASKS = ("flat", "frozen", "ridged")
#: The report's tables the README shows, by their header's first columns.
TABLES = ("| series | seeds |", "| series | runs |", "| series | paired seeds |")
START, END = "<!-- second-db:start -->", "<!-- second-db:end -->"

PER_RUN = """Per run (`summarize.py`; *records* = everything written: counted evaluations, resampled invalid
designs, repeats answered from the cache; *evaluated invalid* = designs sent to the evaluator that came
back self-colliding or unstable; *rejected before evaluation* = the searchers' own counters;
*evaluation s* = time in the evaluator; *search s* = the searcher's own time, from the records' stamps;
runs 1 and 2 are the first minutes of seed-0 runs started by mistake early in session 7, which the
plan resumes later):"""


def report_tables(report_md: str, task: str) -> str:
    """The README's tables of one task's section of ``report.md`` ("" when it has none yet)."""
    marker = f"## {task} (fast fidelity)"
    if marker not in report_md:
        return ""
    section = report_md.split(marker, 1)[1].split("\n## ", 1)[0]
    blocks = [b.strip() for b in section.split("\n\n")]
    return f"**{task}**\n\n" + "\n\n".join(b for b in blocks if b.startswith(TABLES))


def section(when: str) -> str:
    report_md = (D / "report" / "report.md").read_text()
    tables = "\n\n".join(t for t in (report_tables(report_md, task) for task in TASKS) if t)
    per_run = subprocess.run(
        [sys.executable, str(D / "summarize.py")], capture_output=True, text=True, check=True
    ).stdout.strip()
    status = subprocess.run(
        ["glso", "study", "--plan", str(D / "plan.toml"), "--db", str(D / "study.sqlite"), "--status"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    last = "\n".join(status.splitlines()[-2:])
    status_block = f"`glso study --status` {when}:\n\n```\n{last}\n```"
    return f"{START}\n{tables}\n\n{PER_RUN}\n\n{per_run}\n\n{status_block}\n{END}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--when", default="when this section was written", help="the status's caption")
    args = parser.parse_args()
    readme_path = D / "README.md"
    readme = readme_path.read_text()
    if readme.count(START) != 1 or readme.count(END) != 1:
        raise SystemExit(f"{readme_path}: needs one {START} and one {END} marker")
    new = section(args.when)
    readme = re.sub(re.escape(START) + ".*" + re.escape(END), lambda _: new, readme, flags=re.S)
    readme_path.write_text(readme)
    print(f"{readme_path}: second-db section written")


if __name__ == "__main__":
    main()
