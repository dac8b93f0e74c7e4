#!/bin/sh
# The baselines-fast study (issue 7): run from the repository root. Resumable: rerun to continue
# (finished runs are skipped, an interrupted run resumes where it stopped).
#   sh benchmarks/results/baselines-fast/run.sh [WORKERS [GLSO STUDY OPTIONS...]]
# e.g. run.sh 2 --stop-after 150: stop gracefully (and archive) after 150 minutes.
# plan.toml holds the study: the grid (flat and frozen, all five methods, 3 seeds, 200
# evaluations each, GHS's epsilon schedule scaled to the budget), the ablations (glso with the
# nopred and nogram VAEs of models/ on flat) and, since session 8, the five methods on ridged, as
# one study, in the order the plan gives. Stop it with SIGTERM (pkill -f "glso study"): each run
# stops at its next record and the study archives before it exits.
# The database is not committed; records/ is (one compressed file per run, `glso runs archive`).
# This script first restores records/ into the database (nothing changes for runs the database
# already holds as far); the study archives the database into records/ every 10 minutes and when it
# stops (and the last line again, for a study that was killed). Commit records/ to keep them.
# Progress without running anything: add --status to the glso study line.
set -e
WORKERS=${1:-2}
[ $# -gt 0 ] && shift
# the numerical stack the study was started with (constraints.txt); other versions give other records
python benchmarks/check_versions.py
D=benchmarks/results/baselines-fast
mkdir -p "$D/logs"
if ls "$D"/records/*.sqlite.gz > /dev/null 2>&1; then  # a failed restore stops here (set -e)
  glso runs merge "$D"/records/*.sqlite.gz --db "$D/study.sqlite" > "$D/logs/restore.log"
  tail -n 1 "$D/logs/restore.log"
fi
status=0
nice -n 19 glso study --plan "$D/plan.toml" --db "$D/study.sqlite" --workers "$WORKERS" --threads 1 \
  --archive "$D/records" --archive-every 10 "$@" || status=$?
glso runs archive --db "$D/study.sqlite" -o "$D/records" > "$D/logs/archive.log" || status=$?
tail -n 1 "$D/logs/archive.log"
exit "$status"
