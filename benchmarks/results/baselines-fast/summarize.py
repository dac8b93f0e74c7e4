"""Summarise the baselines-fast study database: one row per run (python summarize.py [DB]).

*search s* estimates the searcher's own time (GP fits and EI for glso, the value network's training
for GHS, ...): the time between consecutive records less the evaluator's time of the later one, from
the records' one-second timestamps, leaving out gaps over 15 minutes (the study stopped between
sessions). It is what the run spent outside the simulator."""

from __future__ import annotations

import json
import sqlite3
import sys
from datetime import datetime
from pathlib import Path

COUNTERS = {
    "mcts": ("failed_nonterminal", "failed_known_invalid"),
    "ghs": ("invalid_no_action", "invalid_step_exceeded", "invalid_self_collision"),
    "ga": ("discarded_self_collision",),
}
#: Gaps between records longer than this are the study stopping, not the searcher working.
PAUSE_S = 900


def search_seconds(rows: list[tuple]) -> float:
    """The searcher's time between records (module docstring); rows hold (created_at, seconds)."""
    stamps = [datetime.fromisoformat(r[0].rstrip("Z")) for r in rows]
    wall = evaluator = 0.0
    for i in range(1, len(rows)):
        gap = (stamps[i] - stamps[i - 1]).total_seconds()
        if gap <= PAUSE_S:  # summed first and clipped once: the stamps' rounding evens out
            wall += gap
            evaluator += rows[i][1]
    return max(0.0, wall - evaluator)


def main(db: str) -> None:
    con = sqlite3.connect(db)
    runs = con.execute(
        "SELECT id, method, model, task, seed, budget, status FROM runs ORDER BY id"
    ).fetchall()
    print(
        "| run | method | task | seed | evals | records | best | evaluated invalid | repeats | "
        "rejected before evaluation | evaluation s | search s | status |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for run_id, method, model, task, seed, budget, status in runs:
        name = method + (f"[{model.split('@')[0]}]" if model else "")
        rows = con.execute(
            "SELECT counted, reward, valid, repeat, seconds, info, created_at FROM evaluations "
            "WHERE run_id = ? ORDER BY step",
            (run_id,),
        ).fetchall()
        counted = sum(r[0] for r in rows)
        rewards = [r[1] for r in rows if r[0] and r[1] is not None]
        invalid = sum(1 for r in rows if not r[2] and not r[3])
        repeats = sum(r[3] for r in rows)
        seconds = sum(r[4] for r in rows)
        info = json.loads(rows[-1][5]) if rows else {}
        rejected = ", ".join(f"{k} {info.get(k, 0)}" for k in COUNTERS.get(method, ())) or "-"
        best = f"{max(rewards):.4f}" if rewards else "-"
        search = search_seconds([(r[6], r[4]) for r in rows])
        print(
            f"| {run_id} | {name} | {task} | {seed} | {counted}/{budget} | {len(rows)} | {best} | "
            f"{invalid} | {repeats} | {rejected} | {seconds:.0f} | {search:.0f} | {status} |"
        )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(Path(__file__).with_name("study.sqlite")))
