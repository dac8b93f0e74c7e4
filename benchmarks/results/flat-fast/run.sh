#!/usr/bin/env bash
# glso vs random on flat, fast fidelity, 3 seeds x 100 evaluations (issue 6).
# Usage (from the repository root):
#   nohup benchmarks/results/flat-fast/run.sh random > /dev/null 2>&1 &
#   SEEDS="1" THREADS=1 nohup benchmarks/results/flat-fast/run.sh glso > /dev/null 2>&1 &
# SEEDS (default "0 1 2") and THREADS (MPPI threads, default 2) are optional. Each run resumes where it
# stopped if the script is killed and started again with the same arguments.
set -euo pipefail
HERE=benchmarks/results/flat-fast
DB=$HERE/flat-fast.sqlite
SEEDS=${SEEDS:-"0 1 2"}
THREADS=${THREADS:-2}
mkdir -p "$HERE/logs"
for method in "$@"; do
  for seed in $SEEDS; do
    log="$HERE/logs/$method-s$seed.log"
    echo "== $(date -u +%FT%TZ) start $method seed $seed threads $THREADS" >> "$log"
    nice -n 19 glso optimize --method "$method" --task flat --budget 100 --seed "$seed" --fidelity fast \
      --threads "$THREADS" --db "$DB" --no-video >> "$log" 2>&1
    echo "== $(date -u +%FT%TZ) end $method seed $seed" >> "$log"
  done
done
