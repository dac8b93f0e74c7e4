"""Studies: grids of search runs (tasks x methods x seeds) into one results database.

A study is the layer above ``glso.search``: its plan (``glso.study.plan``) lists the runs, each an
ordinary resumable run of ``glso.search.runner``; ``glso.study.execute`` runs them, several at once in
worker processes, and stops them gracefully; ``glso.study.conduct`` runs a whole study from its
settings (``StudyConfig``: shard, archive, timer, SIGTERM); ``glso.study.progress`` says how far they
have come and how long the rest will take; ``glso.study.merge`` joins the databases of a study's shards and
``glso.study.archive`` keeps its runs as one file each (both through ``glso.study.runcopy``).
``glso study`` is the command line over these pieces, and ``glso report`` (``glso.report.report``)
draws the study's figures from the same database.

    from glso.study import build_jobs, run_study

    if __name__ == "__main__":  # worker processes are spawned: they import this script again
        jobs = build_jobs(["flat"], ["random", "mcts"], [0, 1], budget=20, fidelity="smoke", db=db)
        outcomes = run_study(jobs, workers=2)
"""

from .conduct import StudyConfig, StudyResult, conduct_study, study_jobs
from .execute import NOT_STARTED, ORPHAN_EXIT, STOPPED_EXIT, StudyStop, check_jobs, run_job, run_study
from .plan import (
    PLAN_KEYS,
    PLAN_ORDERS,
    Job,
    build_jobs,
    load_plan,
    no_repeats,
    parse_method_sets,
    parse_seeds,
    parse_shard,
    select_shard,
    split_list,
)
from .progress import (
    PAUSE_S,
    RECENT_EVALUATIONS,
    job_progress,
    recent_seconds_per_evaluation,
    seconds_per_evaluation,
)

__all__ = [
    "NOT_STARTED",
    "ORPHAN_EXIT",
    "PAUSE_S",
    "PLAN_KEYS",
    "PLAN_ORDERS",
    "RECENT_EVALUATIONS",
    "STOPPED_EXIT",
    "Job",
    "StudyConfig",
    "StudyResult",
    "StudyStop",
    "build_jobs",
    "check_jobs",
    "conduct_study",
    "job_progress",
    "load_plan",
    "no_repeats",
    "parse_method_sets",
    "parse_seeds",
    "parse_shard",
    "recent_seconds_per_evaluation",
    "run_job",
    "run_study",
    "seconds_per_evaluation",
    "select_shard",
    "split_list",
    "study_jobs",
]
