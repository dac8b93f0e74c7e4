"""One search run against a results database file, as ``glso optimize`` and ``glso demo`` run it:
the settings checked (and a model loaded) before the database is touched, the run started or
resumed, run to its budget, and its best design written beside the database
(``DB_FOLDER/RUN_LABEL/best.json``, ``best.xml``, ``best.mp4``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from glso.records.store import Store

from .best import best_design_files
from .runner import DEFAULT_MAX_STALL, RunConfig, Runner, RunResult


@dataclass(frozen=True)
class SearchOutcome:
    """A finished (or stopped) run: the runner's result, the run's row, the best design's files
    (``best_design_files``) and the folder they are in."""

    result: RunResult
    run: Any  # glso.records.store.RunInfo
    files: dict[str, Any]
    out_dir: Path


def search_into(
    db: str | Path,
    config: RunConfig,
    *,
    max_stall: int = DEFAULT_MAX_STALL,
    video: bool = True,
    on_open: Callable[[Any, int, bool], None] | None = None,
    on_record: Callable[..., None] | None = None,
) -> SearchOutcome:
    """Run or resume ``config``'s run in the database ``db`` and write its best design's files.

    ``on_open(run, done, new)`` is called once the run's row exists (``done`` evaluations already
    counted; ``new``: started by this call); ``on_record`` is the runner's (``Runner.on_record``)."""
    runner = Runner(None, config, max_stall=max_stall)  # checks every setting, loads the model
    db = Path(db)
    with Store(db) as store:
        store.check_intact()  # damage found now, not after the run's row is written
        runner.store = store
        existing = store.find_run(runner.run_spec)
        run, _ = runner.open()
        if on_open is not None:
            on_open(run, 0 if existing is None else existing.n_counted, existing is None)
        runner.on_record = on_record
        result = runner.run()
        out_dir = db.parent / result.run.label
        files = best_design_files(store, result.run, out_dir, video=video)
    return SearchOutcome(result, result.run, files, out_dir)


__all__ = ["SearchOutcome", "search_into"]
