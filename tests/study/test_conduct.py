"""``conduct_study``: a whole study from ``StudyConfig`` (shard, archive, time limit, stop)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from glso.errors import GlsoError
from glso.study import StudyConfig, conduct_study, study_jobs
from glso.study.archive import PeriodicArchive


def small(tmp_path, **changes) -> StudyConfig:
    config = StudyConfig(
        tasks=("flat",), methods=("random",), seeds=(0, 1), budget=2, fidelity="smoke",
        db=tmp_path / "s.sqlite", threads=1,
    )  # fmt: skip
    return replace(config, **changes)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"budget": 0}, "budget must be at least 1"),
        ({"workers": 0}, "workers must be at least 1"),
        ({"max_stall": 0}, "max_stall must be at least 1"),
        ({"archive_every": 0.0}, "archive_every must be a positive number of minutes"),
        ({"stop_after": float("nan")}, "stop_after must be a positive number of minutes"),
        ({"seeds": (1, 1)}, "seeds: 1 twice"),
    ],
)
def test_study_config_checks_its_values(tmp_path, changes, message):
    with pytest.raises(GlsoError, match=f"^{message}") as exc:
        small(tmp_path, **changes)
    assert exc.value.fields == (next(iter(changes)),)


def test_shards_split_the_grid_and_keep_its_indices(tmp_path):
    jobs, grid = study_jobs(small(tmp_path, seeds=(0, 1, 2), shard=(1, 2)))
    assert grid == 3 and [j.index for j in jobs] == [1] and not (tmp_path / "s.sqlite").exists()


def test_conduct_study_runs_archives_and_resumes(tmp_path):
    config = small(tmp_path, archive=tmp_path / "archive")
    jobs, _ = study_jobs(config)
    with pytest.raises(GlsoError, match="needs an archiver"):
        conduct_study(config, jobs)
    events = []
    result = conduct_study(config, jobs, lambda *event: events.append(event[1]), archiver=PeriodicArchive)
    assert [o["status"] for o in result.outcomes] == ["done", "done"] and not result.stop_reason
    assert len(result.archived) == 2 and len(list((tmp_path / "archive").glob("*.sqlite.gz"))) == 2
    assert "start" in events and "end" in events and not result.errors and not result.unfinished
    again = conduct_study(config, jobs, archiver=PeriodicArchive)
    assert [o["status"] for o in again.outcomes] == ["done", "done"]
