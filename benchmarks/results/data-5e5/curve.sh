#!/bin/sh
# Held-out reconstruction against data size (issue 26): the shipped model's recipe
# (src/glso/model/data/MODEL_CARD.md) at equal steps on nested prefixes of the joined grammar pieces,
# each model measured on the same fresh held-out designs (heldout2k.npz).
#   sh benchmarks/results/data-5e5/curve.sh DATA_DIR [SIZE ...]     (run from the repository root)
# DATA_DIR holds grammar-s100.npz ... grammar-s104.npz and heldout2k.npz (README.md: their commands and
# digests); SIZE defaults to 60000 125000 250000 500000. A size needs the first ceil(SIZE / 100000)
# pieces. Resumable: a training continues its checkpoint (DATA_DIR/curve-SIZE.pt), a finished one is
# left as it is, and a size whose evaluation is written is skipped. Evaluations go to curve/eval-SIZE.json.
# STEPS (default 38684, the shipped model's), WORKERS (default 1), EVAL_N (designs and prior samples
# measured, default 2000) and OUT come from the environment.
set -e
D=${1:?usage: curve.sh DATA_DIR [SIZE ...]}
shift
SIZES=${*:-60000 125000 250000 500000}
STEPS=${STEPS:-38684}
WORKERS=${WORKERS:-1}
EVAL_N=${EVAL_N:-2000}
OUT=${OUT:-benchmarks/results/data-5e5/curve}
mkdir -p "$OUT"
for n in $SIZES; do
  [ -s "$OUT/eval-$n.json" ] && { echo "$n: evaluated ($OUT/eval-$n.json)"; continue; }
  pieces=$(( (n + 99999) / 100000 ))
  joined="$D/grammar-pieces$pieces.npz"
  [ "$pieces" -eq 1 ] && joined="$D/grammar-s100.npz"
  if [ ! -s "$joined" ]; then
    files=""
    s=100
    while [ $s -lt $((100 + pieces)) ]; do files="$files $D/grammar-s$s.npz"; s=$((s + 1)); done
    # shellcheck disable=SC2086
    glso dataset merge $files -o "$joined"
  fi
  prefix="$D/grammar-first$n.npz"
  [ -s "$prefix" ] || glso dataset head "$joined" --n "$n" -o "$prefix"
  model="$D/curve-$n.pt"
  resume=""
  [ -e "$model" ] && resume="--resume"
  # shellcheck disable=SC2086
  glso model train --data "$prefix" -o "$model" $resume --hidden 128 --latent 28 --batch 64 --lr 1e-3 \
    --lr-every 4000 --beta-warmup 4000 --beta-every 1000 --beta-step 0.01 --beta-max 0.1 --gamma 5 \
    --threads 1 --seed 0 --steps "$STEPS" --workers "$WORKERS" -q
  glso model eval --data "$D/heldout2k.npz" --model "$model" --n "$EVAL_N" --seed 0 --json \
    > "$OUT/eval-$n.json.tmp" || { rm -f "$OUT/eval-$n.json.tmp"; exit 1; }
  mv "$OUT/eval-$n.json.tmp" "$OUT/eval-$n.json"
  echo "$n: evaluated ($OUT/eval-$n.json)"
done
