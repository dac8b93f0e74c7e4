"""Write the study's results into this folder's README between markers (run from the repository
root, after ``glso report`` and ``combine.py``; ``publish.sh`` runs it):

* ``<!-- second-db:start -->`` ... ``<!-- second-db:end -->``: per task the second database's report
  tables (best so far, best designs scored again, head to head; ``report/report.md``), the per-run
  table of ``summarize.py`` and the last two lines of ``glso study --status``;
* ``<!-- combined:start -->`` ... ``<!-- combined:end -->``, when the README has them: per task the
  tables of ``combined/report.md`` (where each seed comes from, best so far, head to head, scored
  again).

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
#: The same for combined/report.md.
COMBINED_TABLES = (
    "| series | seed 0",
    "| series | seeds |",
    "| series | paired seeds |",
    "| series | finished runs |",
)
START, END = "<!-- second-db:start -->", "<!-- second-db:end -->"
COMBINED = ("<!-- combined:start -->", "<!-- combined:end -->")

PER_RUN = """Per run (`summarize.py`; *records* = everything written: counted evaluations, resampled invalid
designs, repeats answered from the cache; *evaluated invalid* = designs sent to the evaluator that came
back self-colliding or unstable; *rejected before evaluation* = the searchers' own counters;
*evaluation s* = time in the evaluator; *search s* = the searcher's own time, from the records' stamps;
runs 1 and 2 are the first minutes of seed-0 runs started by mistake early in session 7, which the
plan resumes later):"""


def report_tables(report_md: str, task: str, tables: tuple[str, ...] = TABLES) -> str:
    """The README's ``tables`` of one task's section of ``report_md`` ("" when it has none yet)."""
    marker = f"## {task} (fast fidelity)"
    if marker not in report_md:
        return ""
    section = report_md.split(marker, 1)[1].split("\n## ", 1)[0]
    blocks = [b.strip() for b in section.split("\n\n")]
    return f"**{task}**\n\n" + "\n\n".join(b for b in blocks if b.startswith(tables))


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


def combined_section() -> str:
    report_md = (D / "combined" / "report.md").read_text()
    found = (report_tables(report_md, task, COMBINED_TABLES) for task in TASKS)
    return f"{COMBINED[0]}\n" + "\n\n".join(t for t in found if t) + f"\n{COMBINED[1]}"


def replace_block(readme: str, start: str, end: str, new: str) -> str:
    return re.sub(re.escape(start) + ".*" + re.escape(end), lambda _: new, readme, flags=re.S)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--when", default="when this section was written", help="the status's caption")
    args = parser.parse_args()
    readme_path = D / "README.md"
    readme = readme_path.read_text()
    if readme.count(START) != 1 or readme.count(END) != 1:
        raise SystemExit(f"{readme_path}: needs one {START} and one {END} marker")
    readme = replace_block(readme, START, END, section(args.when))
    written = ["second-db"]
    if readme.count(COMBINED[0]) == 1 and readme.count(COMBINED[1]) == 1:
        readme = replace_block(readme, *COMBINED, combined_section())
        written.append("combined")
    readme_path.write_text(readme)
    print(f"{readme_path}: {' and '.join(written)} section(s) written")


if __name__ == "__main__":
    main()
