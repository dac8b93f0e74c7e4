"""How much of a ``glso`` run's wall time is BO rather than evaluation, read from a results database.

For every ``glso`` run with at least 100 records: its wall time (the gaps between consecutive records,
with stops of the study between sessions left out, as ``glso study --status`` counts them), the
evaluator's share of it, and the median time of an EI step outside the evaluator (the GP fit and the
acquisition's maximisation, plus decoding and the record's write) by how many points the GP had.
Nothing is run again: the figures are the run's own record times, so they hold for the machine and
the load the run had (a study with one run per vCPU, say).

    python benchmarks/bo_share.py --db benchmarks/results/baselines-fast/study.sqlite
"""

from __future__ import annotations

import argparse
import calendar
import itertools
import json
import statistics
import time

from glso.records.store import open_readonly
from glso.study import PAUSE_S


def stamp_seconds(stamp: str) -> int:
    return calendar.timegm(time.strptime(stamp, "%Y-%m-%dT%H:%M:%SZ"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--db", required=True)
    parser.add_argument("--bucket", type=int, default=200, help="GP points per row of the EI-step table")
    args = parser.parse_args()

    print("| run | series | task | seed | status | records | wall h | evaluator h | not evaluating | "
          "EI step s (median) by GP points |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    with open_readonly(args.db) as store:
        for run in store.list_runs():
            if run.method != "glso":
                continue
            rows = store.conn.execute(
                "SELECT step, created_at, seconds, info FROM evaluations WHERE run_id = ? ORDER BY step",
                (run.id,),
            ).fetchall()
            if len(rows) < 100:
                continue
            wall = evaluator = 0.0
            steps: dict[int, list[float]] = {}
            for (_, before, _, _), (step, stamp, seconds, info) in itertools.pairwise(rows):
                gap = stamp_seconds(stamp) - stamp_seconds(before)
                if gap > seconds + PAUSE_S:  # the study stopped in between
                    continue
                wall += gap
                evaluator += seconds
                if json.loads(info).get("phase") == "ei":  # the GP had `step` points
                    steps.setdefault(step // args.bucket * args.bucket, []).append(max(gap - seconds, 0.0))
            table = ", ".join(
                f"{lo}-{lo + args.bucket - 1}: {statistics.median(v):.1f}" for lo, v in sorted(steps.items())
            )
            share = 1.0 - evaluator / wall if wall > 0 else 0.0
            print(
                f"| {run.id} | {run.series} | {run.task} | {run.seed} | {run.status} | {len(rows)} | "
                f"{wall / 3600:.2f} | {evaluator / 3600:.2f} | {100 * share:.0f}% | {table} |"
            )


if __name__ == "__main__":
    main()
