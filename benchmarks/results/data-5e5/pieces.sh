#!/bin/sh
# Make (or finish) this folder's collections in DATA_DIR and check them against SHA256SUMS (issue 26):
#   sh benchmarks/results/data-5e5/pieces.sh DATA_DIR [FILE ...]      (run from the repository root)
# FILE defaults to every file SHA256SUMS names (the five grammar pieces, the held-out designs, the random
# trees). JOBS (default 2) collections run at a time, each with the --workers it was made with (the
# file depends on it), so a lost piece comes back byte for byte; an interrupted one resumes from its
# FILE.parts/. A file already present is only checked. Exits non-zero if any file's digest differs.
set -e
D=${1:?usage: pieces.sh DATA_DIR [FILE ...]}
shift
HERE=$(dirname "$0")
FILES=${*:-$(awk '{print $2}' "$HERE/SHA256SUMS")}
JOBS=${JOBS:-2}
mkdir -p "$D"
command_of() {  # the command that made FILE (README.md)
  case "$1" in
    grammar-s1??.npz) s=${1#grammar-s}; echo "glso collect --n 100000 --seed ${s%.npz} --workers 1" ;;
    heldout2k.npz) echo "glso collect --n 2000 --seed 900 --workers 1" ;;
    random-s100.npz) echo "glso collect --n 500000 --seed 100 --random-topology --workers 2" ;;
    *) echo "pieces.sh: $1: not a file of SHA256SUMS" >&2; return 1 ;;
  esac
}
running=0
for f in $FILES; do
  cmd=$(command_of "$f")
  [ -s "$D/$f" ] && continue
  echo "making $f: $cmd -o $D/$f"
  $cmd -o "$D/$f" -q > "$D/$f.log" 2>&1 &
  running=$((running + 1))
  if [ "$running" -ge "$JOBS" ]; then wait; running=0; fi
done
wait
status=0
for f in $FILES; do
  want=$(awk -v f="$f" '$2 == f {print $1}' "$HERE/SHA256SUMS")
  if [ ! -s "$D/$f" ]; then echo "$f: missing (see $D/$f.log)"; status=1; continue; fi
  got=$(sha256sum "$D/$f" | cut -d' ' -f1)
  if [ "$got" = "$want" ]; then echo "$f: OK"; else echo "$f: digest $got, expected $want"; status=1; fi
done
exit "$status"
