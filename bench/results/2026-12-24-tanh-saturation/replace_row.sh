#!/usr/bin/env bash
# Rule 2 of the pre-registration: once all 20 cells of MODEL have run on the fixed kernel, they
# replace that model's cells in the learning table together, and the table's pages and plots are
# rebuilt. Refuses while any of the model's 20 cells is missing or unevaluated.
#   bash bench/results/2026-12-24-tanh-saturation/replace_row.sh smp   # from the repository root
# The tasks' notes.md (the evidence the results page quotes) are edited by hand afterwards.
set -euo pipefail
cd "$(dirname "$0")/../../.."
MODEL=${1:?usage: replace_row.sh anymorph|amorpheus|smp}
BIN=${BIN:-build/tools/anymorph}
CELLS=bench/results/2026-12-24-tanh-saturation/cells
TABLE=bench/results/learning/bullet-restricted
TASKS="cheetahs walkers humanoids hoppers cheetah_walker_humanoids cheetah_walker_humanoid_hoppers"

missing=0
for task in $TASKS; do
  seeds="0 1 2"; [ "$task" = walkers ] && seeds="0 1 2 3 4"
  for s in $seeds; do
    if [ ! -f "$CELLS/$task/$MODEL/seed$s/eval_train_actor.json" ]; then
      echo "not yet run: $task $MODEL seed $s" >&2
      missing=$((missing + 1))
    fi
  done
done
[ "$missing" -eq 0 ] || { echo "$missing of $MODEL's 20 cells are missing; nothing replaced" >&2; exit 1; }

for task in $TASKS; do
  git rm -rq --ignore-unmatch "$TABLE/$task/$MODEL"
  rm -rf "${TABLE:?}/$task/$MODEL"
  mkdir -p "$TABLE/$task"
  cp -r "$CELLS/$task/$MODEL" "$TABLE/$task/$MODEL"
  git add "$TABLE/$task/$MODEL"
  "$BIN" experiment --summary-only --threads 1 --out "$TABLE/$task" > /dev/null
  echo "replaced $TABLE/$task/$MODEL"
done
"$BIN" results --root "$TABLE" --title "The learning table (bullet)"
