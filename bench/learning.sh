#!/usr/bin/env bash
# The learning benchmark: every task x model x seed as one `anymorph experiment` cell, JOBS cells
# at a time with one thread each, each invocation stopped after MINUTES (checkpointed, not
# evaluated); run the same command again to continue. A cell is evaluated (training and held-out
# bodies, beside the random and zero policies) once it reaches STEPS; OUT/<task>/summary.md
# covers every cell of the task. `bench/learning.sh collect` then copies the small files that
# results need (configs, logs, evaluations, actors; never checkpoints) into bench/results/learning/,
# then rebuilds each task's summary.md and plots there, and DEST/results.md over every task.
# UNTIL=06:20 instead gives each cell the time left before then (a time already past means that
# time tomorrow), so a long queue of cells fills a sitting and stops with it (cells that would
# get under MIN_MINUTES are skipped, not started).
# PHYSICS=mujoco trains and evaluates on MuJoCo (give each physics its own OUT). EXTRA="--critic
# amorpheus" adds flags to every cell's command (give each variant its own OUT).
#   TASKS="cheetahs walkers" MODELS="anymorph smp" SEEDS="0 1 2" MINUTES=60 bench/learning.sh
#   CELLS="humanoids:anymorph:0 cheetahs:smp:1" JOBS=1 UNTIL=06:20 bench/learning.sh
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-build/tools/anymorph}
OUT=${OUT:-runs/table}
TASKS=${TASKS:-cheetahs walkers humanoids hoppers cheetah_walker_humanoids cheetah_walker_humanoid_hoppers}
MODELS=${MODELS:-anymorph amorpheus smp}
SEEDS=${SEEDS:-0 1 2}
STEPS=${STEPS:-300000}
MINUTES=${MINUTES:-60}
JOBS=${JOBS:-2}
PHYSICS=${PHYSICS:-bullet}
UNTIL=${UNTIL:-}              # a time of day (date -d): cells queue until then, each with the rest
MIN_MINUTES=${MIN_MINUTES:-8} # a cell with less time than this left before UNTIL is not started
DEST=${DEST:-bench/results/learning/$PHYSICS}
EXTRA=${EXTRA:-}              # more flags for every cell's experiment command

if [ "${1:-}" = collect ]; then
  for task in $TASKS; do
    [ -d "$OUT/$task" ] || continue
    # FINISHED_ONLY=1 leaves out cells not yet evaluated (a stopped cell's files stay in OUT).
    picked=()
    for cell in "$OUT/$task"/*/seed*; do
      [ -f "$cell/config.toml" ] || continue
      [ -n "${FINISHED_ONLY:-}" ] && [ ! -f "$cell/eval_train_actor.json" ] && continue
      picked+=("$cell")
    done
    if [ ${#picked[@]} -eq 0 ] && [ ! -d "$DEST/$task" ]; then
      echo "nothing to collect from $OUT/$task"
      continue
    fi
    mkdir -p "$DEST/$task"
    [ -d "$OUT/$task/baselines" ] && cp -r "$OUT/$task/baselines" "$DEST/$task/"
    for cell in "${picked[@]}"; do
      d="$DEST/$task/${cell#"$OUT/$task/"}"
      mkdir -p "$d"
      for f in config.toml config.json log.csv sessions.csv eval_train_actor.json \
               eval_test_actor.json robustness_train.csv validation.csv eval_validation_actor.json \
               eval_validation_best_val.json eval_train_best_val.json eval_test_best_val.json; do
        [ -f "$cell/$f" ] && cp "$cell/$f" "$d/"
      done
      # The actors of a finished (evaluated) cell; an unfinished one changes at the next sitting.
      [ -f "$cell/eval_train_actor.json" ] && cp "$cell/actor.safetensors" "$d/"
      [ -f "$cell/eval_train_best_val.json" ] && cp "$cell/actor_best_val.safetensors" "$d/"
      true
    done
    # The task's page and plots over every cell DEST holds, OUT's and earlier sittings' alike.
    "$BIN" experiment --summary-only --threads 1 --out "$DEST/$task" > /dev/null
    echo "collected $OUT/$task -> $DEST/$task"
  done
  "$BIN" results --root "$DEST" --title "The learning table ($PHYSICS)"
  exit 0
fi

cells=()
if [ -n "${CELLS:-}" ]; then  # an explicit queue, e.g. CELLS="walkers:anymorph:1 cheetahs:smp:0"
  for c in $CELLS; do cells+=("${c//:/ }"); done
else
  for task in $TASKS; do for model in $MODELS; do for seed in $SEEDS; do
    cells+=("$task $model $seed")
  done; done; done
fi
# One cell; its time limit is MINUTES, or what is left before UNTIL when that is given.
run_cell() {
  local task=$1 model=$2 seed=$3 minutes=$MINUTES log
  if [ -n "$UNTIL" ]; then
    minutes=$(( (UNTIL_S - $(date +%s)) / 60 ))
    if [ "$minutes" -lt "$MIN_MINUTES" ]; then
      echo "cell $task $model $seed skipped: $minutes minutes left before $UNTIL"
      return 0
    fi
  fi
  mkdir -p "$OUT/$task"
  log="$OUT/$task/$model.seed$seed.txt"
  echo "$(date -u +%FT%TZ) cell $task $model $seed: up to $minutes minutes" >> "$log"
  "$BIN" experiment --task "$task" --models "$model" --seeds "$seed" --steps "$STEPS" \
    --physics "$PHYSICS" $EXTRA --threads 1 --max-minutes "$minutes" --no-robustness --quiet \
    --out "$OUT/$task" >> "$log" 2>&1 || echo "cell $task $model $seed failed (see $log)"
}
export -f run_cell
UNTIL_S=
if [ -n "$UNTIL" ]; then  # resolved once, so "+90 minutes" means 90 minutes from now
  UNTIL_S=$(date -d "$UNTIL" +%s) || { echo "UNTIL='$UNTIL' is not a time date -d reads" >&2; exit 1; }
  # A bare time of day already past means that time tomorrow (a sitting that runs past midnight).
  if [[ "$UNTIL" =~ ^[0-9]{1,2}:[0-9]{2}$ ]] && [ "$UNTIL_S" -le "$(date +%s)" ]; then
    UNTIL_S=$(date -d "tomorrow $UNTIL" +%s)
  fi
fi
export EXTRA BIN OUT STEPS MINUTES UNTIL UNTIL_S MIN_MINUTES PHYSICS
printf '%s\n' "${cells[@]}" | xargs -P "$JOBS" -L 1 bash -c 'run_cell "$@"' _
for task in $TASKS; do [ -f "$OUT/$task/summary.md" ] && echo "summary: $OUT/$task/summary.md"; done
true
