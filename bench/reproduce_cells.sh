#!/usr/bin/env bash
# Which committed learning cells does this build reproduce? For every run directory under ROOT
# (one with config.toml and log.csv), `anymorph reproduce` trains its first steps again (STEPS, or
# the command's default: the rows of the first 8,000 steps, and the first row at least) and
# compares the logs. One CSV line per cell goes to OUT: the cell, yes or no, and where
# its log departs. JOBS cells run at a time, each on its run's own thread count.
#   ROOT=bench/results/learning/bullet-restricted OUT=reproduced.csv bench/reproduce_cells.sh
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-build/tools/anymorph}
ROOT=${ROOT:-bench/results/learning/bullet-restricted}
OUT=${OUT:-reproduced.csv}
STEPS=${STEPS:-}
JOBS=${JOBS:-2}

check_cell() {  # one run directory -> one CSV line
  local dir=$1 msg
  if msg=$("$BIN" reproduce --run "$dir" ${STEPS:+--steps "$STEPS"} 2>&1); then
    echo "$dir,yes,"
  else
    echo "$dir,no,\"${msg//\"/\'}\""
  fi
}
export -f check_cell
export BIN STEPS
echo "cell,reproduced,detail" > "$OUT"
find "$ROOT" -name config.toml -printf '%h\n' | sort | while read -r d; do
  [ -f "$d/log.csv" ] && echo "$d"
done | xargs -P "$JOBS" -I{} bash -c 'check_cell "$1"' _ {} | sort >> "$OUT"
echo "$(($(wc -l < "$OUT") - 1)) cells, $(grep -c ',yes,' "$OUT" || true) reproduced -> $OUT"
