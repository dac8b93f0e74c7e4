"""benchmarks/results/baselines-fast/combine.py: the study's two databases as one grid."""

from __future__ import annotations

import csv
import importlib.util
import json
import sys
from pathlib import Path

from glso.report.report import EVALUATION_COLUMNS

ROOT = Path(__file__).resolve().parent.parent


def load():
    path = ROOT / "benchmarks" / "results" / "baselines-fast" / "combine.py"
    spec = importlib.util.spec_from_file_location("combine", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def write_source(folder: Path, runs: list[dict]) -> tuple[Path, Path]:
    """A report folder with evaluations.csv and a runs.json beside it for ``runs`` (each: id, series,
    seed, status, evaluations in runs.json, rewards in the CSV)."""
    folder.mkdir(parents=True)
    with open(folder / "evaluations.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(EVALUATION_COLUMNS)
        for run in runs:
            best = float("-inf")
            for i, r in enumerate(run["rewards"]):
                best = max(best, r)
                w.writerow(
                    ["flat", "fast", run["series"], run["seed"], run["id"], i + 1, r, 1, best, f"h{i}"]
                )
    info = [
        {"id": r["id"], "status": r["status"], "evaluations": r["evaluations"], "budget": 4} for r in runs
    ]
    (folder / "runs.json").write_text(json.dumps(info))
    return folder, folder / "runs.json"


def test_each_seed_comes_from_one_database_by_the_rules(tmp_path):
    combine = load()
    first = combine.Source("first", "a", *write_source(tmp_path / "first", [
        dict(id=1, series="random", seed=0, status="done", evaluations=4, rewards=[4.0, 4.1, 4.1, 4.2]),
        dict(id=2, series="random", seed=1, status="done", evaluations=4, rewards=[4.0, 4.0, 4.3, 4.3]),
        dict(id=3, series="glso", seed=0, status="running", evaluations=2, rewards=[4.0, 4.5]),
    ])).load()  # fmt: skip
    second = combine.Source("second", "b", *write_source(tmp_path / "second", [
        # both finished seed 0: the second's is taken
        dict(id=7, series="random", seed=0, status="done", evaluations=4, rewards=[4.0, 4.0, 4.0, 4.05]),
        # finished by the first only: the first's, though the second's is under way
        dict(id=8, series="random", seed=1, status="running", evaluations=3, rewards=[4.0, 4.9, 4.9]),
        # neither finished: the longer
        dict(id=9, series="glso", seed=0, status="running", evaluations=3, rewards=[4.0, 4.2, 4.2]),
        # runs.json says done, but the report's curve is shorter (written before the run ended)
        dict(id=10, series="glso", seed=1, status="done", evaluations=4, rewards=[4.0, 4.6, 4.6]),
    ])).load()  # fmt: skip
    chosen = combine.choose([first, second])
    picked = {key[2:]: (source.name, run_id) for key, (source, run_id) in chosen.items()}
    assert picked == {
        ("random", 0): ("second", 7),
        ("random", 1): ("first", 2),
        ("glso", 0): ("second", 9),
        ("glso", 1): ("second", 10),
    }
    (group,) = combine.groups_of(chosen)
    statuses = {
        (n, rc.run.seed): (rc.run.status, len(rc.curve)) for n, runs in group.series.items() for rc in runs
    }
    assert statuses[("glso", 1)] == ("running", 3)  # not finished until its curve is whole
    assert statuses[("random", 1)] == ("done", 4)
