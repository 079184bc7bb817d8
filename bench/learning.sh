#!/usr/bin/env bash
# The learning benchmark: every task x model x seed as one `anymorph experiment` cell, JOBS cells
# at a time with one thread each, each invocation stopped after MINUTES (checkpointed, not
# evaluated); run the same command again to continue. A cell is evaluated (training and held-out
# bodies, beside the random and zero policies) once it reaches STEPS; OUT/<task>/summary.md
# covers every cell of the task. `bench/learning.sh collect` then copies the small files that
# results need (configs, logs, evaluations, actors, summaries, plots; never checkpoints) into
# bench/results/learning/ and rebuilds DEST/results.md, the page over every task there.
# PHYSICS=mujoco trains and evaluates on MuJoCo (give each physics its own OUT).
#   TASKS="cheetahs walkers" MODELS="anymorph smp" SEEDS="0 1 2" MINUTES=60 bench/learning.sh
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
DEST=${DEST:-bench/results/learning/$PHYSICS}

if [ "${1:-}" = collect ]; then
  for task in $TASKS; do
    [ -d "$OUT/$task" ] || continue
    mkdir -p "$DEST/$task"
    for f in summary.md plots baselines; do
      [ -e "$OUT/$task/$f" ] && cp -r "$OUT/$task/$f" "$DEST/$task/"
    done
    for cell in "$OUT/$task"/*/seed*; do
      [ -f "$cell/config.toml" ] || continue
      d="$DEST/$task/${cell#"$OUT/$task/"}"
      mkdir -p "$d"
      for f in config.toml config.json log.csv eval_train_actor.json eval_test_actor.json \
               robustness_train.csv; do
        [ -f "$cell/$f" ] && cp "$cell/$f" "$d/"
      done
      # The actor of a finished (evaluated) cell; an unfinished one changes at the next sitting.
      [ -f "$cell/eval_train_actor.json" ] && cp "$cell/actor.safetensors" "$d/"
      true
    done
    echo "collected $OUT/$task -> $DEST/$task"
  done
  "$BIN" results --root "$DEST" --title "The learning table ($PHYSICS)"
  exit 0
fi

cells=()
for task in $TASKS; do for model in $MODELS; do for seed in $SEEDS; do
  cells+=("$task $model $seed")
done; done; done
printf '%s\n' "${cells[@]}" | xargs -P "$JOBS" -L 1 sh -c '
  task=$0 model=$1 seed=$2
  mkdir -p "'"$OUT"'/$task"
  "'"$BIN"'" experiment --task "$task" --models "$model" --seeds "$seed" --steps "'"$STEPS"'" \
    --physics "'"$PHYSICS"'" \
    --threads 1 --max-minutes "'"$MINUTES"'" --no-robustness --quiet --out "'"$OUT"'/$task" \
    >> "'"$OUT"'/$task/$model.seed$seed.txt" 2>&1 || echo "cell $task $model $seed failed (see '"$OUT"'/$task/$model.seed$seed.txt)"'
for task in $TASKS; do [ -f "$OUT/$task/summary.md" ] && echo "summary: $OUT/$task/summary.md"; done
