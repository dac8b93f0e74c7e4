"""Where ``glso demo``'s time goes: CPU and wall seconds per phase of one demo run, in this process.

    python benchmarks/demo_phases.py [--db DIR/glso.sqlite] [--init N] [--budget N] [--seed S]
                                     [--log phases.jsonl]

Runs ``glso demo`` (the command itself, with the given options passed on) with timers around its
parts and prints, per phase, the CPU seconds (``time.process_time``: every thread of the process,
MPPI's rollout threads included) and the wall seconds:

* ``start-up``: from the script's start to the searcher's first proposal (imports, the VAE's load,
  the database);
* ``propose (init)`` / ``propose (BO)``: the searcher's ``ask``: a uniform point and its decoding,
  or a GP fit, the EI maximisation and the decoding;
* ``simulate (init)`` / ``simulate (BO)``: the evaluations (MPPI episodes) of the designs it proposed;
  ``repeat`` answers (designs the run had evaluated) are counted apart;
* ``record``: the runner's store writes and the searcher's ``tell``;
* ``best files + video``: the best design's JSON, MJCF and gait video when the run ends;
* ``curve``: the reward curve (``curve.png``).

On a busy machine wall seconds only say how busy it was; the CPU seconds are what the work costs,
inflated somewhat by the load (shared caches and cores). ``--log`` writes one JSON line per record
(step, phase, repeat, CPU and wall of its proposal and of its simulation) for a closer look.
The run's designs and rewards are those of ``glso demo`` with the same options and thread count.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path

START_CPU, START_WALL = time.process_time(), time.perf_counter()


class Clock:
    """CPU and wall seconds added up per phase name."""

    def __init__(self) -> None:
        self.cpu: dict[str, float] = defaultdict(float)
        self.wall: dict[str, float] = defaultdict(float)
        self.count: dict[str, int] = defaultdict(int)
        self.last: tuple[float, float] = (0.0, 0.0)

    @contextmanager
    def phase(self, name: str):
        cpu, wall = time.process_time(), time.perf_counter()
        try:
            yield
        finally:
            self.last = (time.process_time() - cpu, time.perf_counter() - wall)
            self.cpu[name] += self.last[0]
            self.wall[name] += self.last[1]
            self.count[name] += 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--db", type=Path, default=Path("runs-demo-phases") / "glso.sqlite")
    parser.add_argument("--init", type=int, default=None)
    parser.add_argument("--budget", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--log", type=Path, default=None)
    parser.add_argument("--fidelity", default=None, help="(smoke: a check of the script)")
    args = parser.parse_args()
    if args.db.exists():
        raise SystemExit(f"{args.db}: exists; the phases are those of a fresh run")

    import glso.report.plots as plots
    import glso.search.session as session
    from glso.cli import main as glso_main
    from glso.records.store import Store
    from glso.search.latent_bo import LatentBO
    from glso.search.runner import Runner

    clock = Clock()
    first_ask: list[tuple[float, float]] = []
    lines: list[dict] = []
    pending: dict[str, float] = {}

    ask, evaluate, append, tell = LatentBO.ask, Runner._evaluate, Store.append, LatentBO.tell
    best_files, curve = session.best_design_files, plots.plot_best_so_far

    def timed_ask(self):  # type: ignore[no-untyped-def]
        if not first_ask:
            first_ask.append((time.process_time() - START_CPU, time.perf_counter() - START_WALL))
        phase = "init" if self.phase(self.n_asked) == "init" else "BO"
        with clock.phase(f"propose ({phase})"):
            candidate = ask(self)
        pending["ask_cpu"], pending["ask_wall"] = clock.last
        return candidate

    def timed_evaluate(self, candidate, step, n_counted, cache):  # type: ignore[no-untyped-def]
        phase = "init" if candidate.info.get("phase") == "init" else "BO"
        cpu, wall = time.process_time(), time.perf_counter()
        record = evaluate(self, candidate, step, n_counted, cache)
        spent = (time.process_time() - cpu, time.perf_counter() - wall)
        name = "repeat" if record.repeat else f"simulate ({phase})"
        clock.cpu[name] += spent[0]
        clock.wall[name] += spent[1]
        clock.count[name] += 1
        lines.append(
            {
                "step": step, "phase": candidate.info.get("phase"), "repeat": record.repeat,
                "valid": record.valid, "reward": record.reward, "eval_cpu": spent[0],
                "eval_wall": spent[1], **pending,
            }
        )  # fmt: skip
        return record

    def timed_append(self, run, record):  # type: ignore[no-untyped-def]
        with clock.phase("record"):
            return append(self, run, record)

    def timed_tell(self, record):  # type: ignore[no-untyped-def]
        with clock.phase("record"):
            return tell(self, record)

    def timed_best_files(*a, **k):  # type: ignore[no-untyped-def]
        with clock.phase("best files + video"):
            return best_files(*a, **k)

    def timed_curve(*a, **k):  # type: ignore[no-untyped-def]
        with clock.phase("curve"):
            return curve(*a, **k)

    LatentBO.ask, Runner._evaluate, Store.append, LatentBO.tell = (
        timed_ask, timed_evaluate, timed_append, timed_tell
    )  # fmt: skip
    session.best_design_files = timed_best_files
    plots.plot_best_so_far = timed_curve  # demo_cmd imports it when it runs

    argv = ["demo", "--db", str(args.db), "--seed", str(args.seed)]
    for flag, value in (
        ("--init", args.init),
        ("--budget", args.budget),
        ("--threads", args.threads),
        ("--fidelity", args.fidelity),
    ):
        if value is not None:
            argv += [flag, str(value)]
    try:
        glso_main(argv)
    except SystemExit as exc:
        if exc.code:
            raise
    total = (time.process_time() - START_CPU, time.perf_counter() - START_WALL)

    rows = [("start-up", *first_ask[0], 1)] if first_ask else []
    for name in (
        "propose (init)", "simulate (init)", "propose (BO)", "simulate (BO)", "repeat", "record",
        "best files + video", "curve",
    ):  # fmt: skip
        if clock.count[name]:
            rows.append((name, clock.cpu[name], clock.wall[name], clock.count[name]))
    print(f"\n{'phase':<20} {'CPU s':>8} {'wall s':>8} {'calls':>6}", file=sys.stderr)
    for name, cpu, wall, count in rows:
        print(f"{name:<20} {cpu:8.1f} {wall:8.1f} {count:6d}", file=sys.stderr)
    print(f"{'total':<20} {total[0]:8.1f} {total[1]:8.1f}", file=sys.stderr)
    if args.log is not None:
        with args.log.open("w") as fh:
            for line in lines:
                fh.write(json.dumps(line) + "\n")
            fh.write(json.dumps({"phases": rows, "total": total}) + "\n")


if __name__ == "__main__":
    main()
