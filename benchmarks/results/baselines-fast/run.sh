#!/bin/sh
# The baselines-fast study (issue 7): run from the repository root. Resumable: rerun to continue.
# Stage 1 (what fitted on the shared 2-vCPU machine): flat, the four baselines, seed 0, 50 evaluations.
set -e
DB=benchmarks/results/baselines-fast/study.sqlite
nice -n 19 glso study --tasks flat --methods random,mcts,ghs,ga --seeds 1 --budget 50 \
  --fidelity fast --db "$DB" --workers 2 --threads 1
