#!/bin/sh
# The study-v2 comparison (plan.toml): run from the repository root. Resumable: rerun to continue
# (finished runs are skipped, an interrupted run resumes where it stopped).
#   sh benchmarks/results/study-v2/run.sh [WORKERS [GLSO STUDY OPTIONS...]]
# e.g. run.sh 2 --stop-after 150: stop gracefully (and archive) after 150 minutes.
# The database is not committed; records/ is (one compact file per run, glso runs archive): this script
# restores records/ first, and the study archives into it every 30 minutes and when it stops.
# Progress without running anything: add --status.
set -e
WORKERS=${1:-2}
[ $# -gt 0 ] && shift
python benchmarks/check_versions.py   # the pinned numerical stack (constraints.txt)
D=benchmarks/results/study-v2
mkdir -p "$D/logs" "$D/records"
if ls "$D"/records/*.sqlite.gz > /dev/null 2>&1; then
  glso runs merge "$D"/records/*.sqlite.gz --db "$D/study.sqlite" > "$D/logs/restore.log"
  tail -n 1 "$D/logs/restore.log"
fi
status=0
nice -n 19 glso study --plan "$D/plan.toml" --db "$D/study.sqlite" --workers "$WORKERS" --threads 1 \
  --archive "$D/records" --archive-every 30 "$@" || status=$?
glso runs archive --db "$D/study.sqlite" -o "$D/records" > "$D/logs/archive.log" || status=$?
tail -n 1 "$D/logs/archive.log"
exit "$status"
