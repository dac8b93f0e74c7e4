#!/bin/sh
# The baselines-fast study (issue 7): run from the repository root. Resumable: rerun to continue
# (finished runs are skipped, an interrupted run resumes where it stopped).
#   sh benchmarks/results/baselines-fast/run.sh [WORKERS] [METHODS]
# (a method subset runs the same runs as the full grid, which skips them once they are done)
# Stage 1 (session 1): flat, the four baselines, seed 0, 50 evaluations (runs 1-4 of the database).
# Stage 2 (the grid): flat and frozen, all five methods, 3 seeds, 200 evaluations each; GHS's
# epsilon schedule is scaled to the budget (num_iterations = 200, see docs/baselines.md).
set -e
DB=benchmarks/results/baselines-fast/study.sqlite
WORKERS=${1:-2}
METHODS=${2:-glso,random,mcts,ghs,ga}  # a subset (e.g. random,mcts,ghs,ga) runs part of the grid
nice -n 19 glso study --tasks flat,frozen --methods "$METHODS" --seeds 3 --budget 200 \
  --fidelity fast --db "$DB" --workers "$WORKERS" --threads 1 --set ghs.num_iterations=200
# Stage 3 (the ablations, flat only): glso with the nopred and nogram VAEs of models/ (trained with the
# shipped model's recipe and step count, see models/README.md), into the same database.
if [ "${ABLATIONS:-1}" = 1 ]; then
  M=benchmarks/results/baselines-fast/models
  nice -n 19 glso study --tasks flat --methods "glso:$M/nopred.pt,glso:$M/nogram.pt" --seeds 3 \
    --budget 200 --fidelity fast --db "$DB" --workers "$WORKERS" --threads 1
fi
