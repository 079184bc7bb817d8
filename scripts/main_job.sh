#!/usr/bin/env bash
# The main job, under 10 minutes on a 2-core machine once scripts/setup.sh has built the tree:
#  1. zero-shot: the shipped AnyMorph actors (pretrained/<task>/, each made by the anymorph command
#     its manifest.json gives) on the held-out bodies of every family, against the random and the
#     zero policy, every number simulated now;
#  2. a short training from scratch on one body, evaluated against random and zero: 20k steps is
#     what this job can afford, and the humanoid learns to stay up and lean forward within them
#     (a cheetah needs about 50k, bench/results/2026-12-20-critic.md);
#  3. pictures: a rendered zero-shot episode and the learning curve (PNG).
# The last line is one JSON object with the zero-shot summary per family.
#   OUT=runs/main_job STEPS=20000 EPISODES=20 THREADS=2 bash scripts/main_job.sh
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-build/tools/anymorph}
OUT=${OUT:-runs/main_job}
EPISODES=${EPISODES:-20}
THREADS=${THREADS:-2}
STEPS=${STEPS:-20000}
BODY=${BODY:-humanoid_2d_9_full}
PRETRAINED=${PRETRAINED:-pretrained}
start=$(date +%s)
[ -x "$BIN" ] || { echo "main_job: $BIN not found; run bash scripts/setup.sh first" >&2; exit 1; }
mkdir -p "$OUT"

# The summary object of `eval --policy all --out`: {"actor":{...},"random":{...},"zero":{...}}.
summary_of() { sed -n 's/.*"summary":\({.*}\)}$/\1/p' "$1"; }

echo "== 1. zero-shot on held-out bodies: shipped actors against random and zero =="
json_families=""
for family in cheetah walker humanoid; do
  task=${family}s
  weights=$PRETRAINED/$task/actor.safetensors
  [ -f "$weights" ] || { echo "main_job: $weights is missing" >&2; exit 1; }
  echo
  # An early-stopped actor (manifest "validation") was kept at its best return on bodies it did
  # not train on: task bodies held back from training, or generated ones.
  held=$(python3 -c 'import json, os, sys
v = json.load(open(sys.argv[1])).get("validation")
print(", ".join(os.path.basename(b).removesuffix(".xml") for b in v["bodies"]) if v else "")' \
    "$PRETRAINED/$task/manifest.json")
  echo "-- $family: trained on the $task task's training bodies${held:+ (not on its validation bodies), kept at its best return on validation bodies $held} ($PRETRAINED/$task/manifest.json)"
  "$BIN" eval --weights "$weights" --task "$task" --split test --policy all \
    --episodes "$EPISODES" --threads "$THREADS" --out "$OUT/zero_shot_$family.json"
  json_families+="${json_families:+, }\"$family\": $(summary_of "$OUT/zero_shot_$family.json")"
done

echo
echo "== 2. a short training from scratch on $BODY ($STEPS steps, the training defaults) =="
# A finished run of this body and budget is reused; anything else in $OUT/train is not this job's.
if [ -f "$OUT/train/checkpoint.bin" ] &&
   grep -qx "morphs = \[\"$BODY\"\]" "$OUT/train/config.toml" &&
   grep -qx "steps = $STEPS" "$OUT/train/config.toml"; then
  echo "reusing the run in $OUT/train (delete it to train again)"
else
  if [ -e "$OUT/train" ]; then
    echo "main_job: $OUT/train holds another run (not $BODY for $STEPS steps); move it away or choose another OUT" >&2
    exit 1
  fi
  "$BIN" train --morphs "$BODY" --steps "$STEPS" --threads "$THREADS" --seed 0 --quiet \
    --checkpoint-every "$STEPS" --out "$OUT/train"
fi
"$BIN" eval --run "$OUT/train" --split train --policy all --episodes 5 --threads "$THREADS" \
  --out "$OUT/train_eval.json"

echo
echo "== 3. pictures =="
"$BIN" plot --runs "$OUT/train" --out "$OUT/plots" --threads "$THREADS"
"$BIN" render --weights "$PRETRAINED/cheetahs/actor.safetensors" --morph cheetah_6_front \
  --out "$OUT/zero_shot_cheetah_6_front.png"
"$BIN" render --weights "$PRETRAINED/walkers/actor.safetensors" --morph walker_6_main \
  --out "$OUT/zero_shot_walker_6_main.png"
echo "learning curve:   $OUT/plots/training_curves.png"
echo "zero-shot frames: $OUT/zero_shot_cheetah_6_front.png, $OUT/zero_shot_walker_6_main.png"

seconds=$(($(date +%s) - start))
echo
echo "{\"zero_shot\": {$json_families}, \"training\": {\"$BODY\": $(summary_of "$OUT/train_eval.json")}, \"seconds\": $seconds}"
