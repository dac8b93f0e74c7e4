#!/bin/sh
# The baselines-fast study (issue 7): run from the repository root. Resumable: rerun to continue
# (finished runs are skipped, an interrupted run resumes where it stopped).
#   sh benchmarks/results/baselines-fast/run.sh [WORKERS]
# Stage 1 (session 1): flat, the four baselines, seed 0, 50 evaluations (runs 1-4 of the database).
# Stage 2 (the grid): flat and frozen, all five methods, 3 seeds, 200 evaluations each; GHS's
# epsilon schedule is scaled to the budget (num_iterations = 200, see docs/baselines.md).
set -e
DB=benchmarks/results/baselines-fast/study.sqlite
WORKERS=${1:-2}
nice -n 19 glso study --tasks flat,frozen --methods glso,random,mcts,ghs,ga --seeds 3 --budget 200 \
  --fidelity fast --db "$DB" --workers "$WORKERS" --threads 1 --set ghs.num_iterations=200
