"""The status table of this folder's README, from the study's database (restored by ``run.sh``).

    python benchmarks/results/study-v2/status.py [--db benchmarks/results/study-v2/study.sqlite]

One row per run that has started: finished runs first, by task and then by recorded best (highest
first), then the runs under way. The bests are the runs' recorded maxima at ``fast``, not re-scored.
"""

from __future__ import annotations

import argparse
import datetime as dt

from glso.records.store import open_readonly

TASKS = ("flat", "frozen", "ridged", "wall")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", default="benchmarks/results/study-v2/study.sqlite")
    args = ap.parse_args()
    with open_readonly(args.db) as store:
        runs = [r for r in store.list_runs() if r.n_counted > 0]
    order = {t: i for i, t in enumerate(TASKS)}

    def key(r):
        return (r.status == "running", order.get(r.task, len(TASKS)), r.task, -(r.best_reward or 0.0), r.id)

    done = sum(r.status == "done" for r in runs)
    now = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    print(f"{done} runs finished, {sum(r.status == 'running' for r in runs)} under way ({now})\n")
    print("| run | evaluations | best so far (`fast`, recorded) |")
    print("|---|---|---|")
    for r in sorted(runs, key=key):
        what = (
            r.method
            if not r.options
            else f"{r.method} ({', '.join(f'{k}={v}' for k, v in r.options.items())})"
        )
        if r.model and r.method.startswith("glso") and "default_vae" not in r.model:
            what += f" [{r.model}]"
        state = {"done": "done", "running": "under way"}.get(r.status, r.status)
        best = "" if r.best_reward is None else f"{r.best_reward:.3f}"
        print(f"| `{what}` {r.task} seed {r.seed} | {r.n_counted} / {r.budget} ({state}) | {best} |")


if __name__ == "__main__":
    main()
