#!/bin/sh
# The baselines-fast study (issue 7): run from the repository root. Resumable: rerun to continue
# (finished runs are skipped, an interrupted run resumes where it stopped).
#   sh benchmarks/results/baselines-fast/run.sh [WORKERS]
# plan.toml holds the study: stage 2 (the grid: flat and frozen, all five methods, 3 seeds,
# 200 evaluations each, GHS's epsilon schedule scaled to the budget) and stage 3 (the ablations: glso
# with the nopred and nogram VAEs of models/ on flat), run as one study, seed-major across both.
# Stage 1 (session 1): flat, the four baselines, seed 0, 50 evaluations (deleted since).
# Progress without running anything: add --status to the glso study line.
set -e
WORKERS=${1:-2}
nice -n 19 glso study --plan benchmarks/results/baselines-fast/plan.toml \
  --db benchmarks/results/baselines-fast/study.sqlite --workers "$WORKERS" --threads 1
