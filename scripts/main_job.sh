#!/usr/bin/env bash
# The main job, small enough for a 2-core machine in under 10 minutes: train AnyMorph (small
# preset) with TD3 on the cheetahs task's 12 training bodies, then evaluate it on them and
# zero-shot on the 3 held-out cheetahs. Pass extra `anymorph train` flags to change it.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-build/tools/anymorph}
RUN=${RUN:-runs/main_cheetahs}
if [ -f "$RUN/checkpoint.bin" ]; then
  echo "reusing the finished run in $RUN (delete it to train again)"
else
  # The AnyMorph actor with the authors' limb critic (--critic amorpheus): with the token critic
  # the actor learned to stand still, not to run. Updates interleaved over the bodies: in turns
  # of a thousand updates per body the 12-body task did not take off (bench/README.md, "Learning").
  "$BIN" train --task cheetahs --preset small --steps "${STEPS:-9600}" --start-steps 1200 \
    --max-episode-steps 100 --batch-size 64 --seed 0 --critic amorpheus --lr 3e-4 --tau 0.005 \
    --update-order interleaved \
    --out "$RUN" "$@"
fi
echo
echo "== training morphologies (deterministic policy, 5 episodes each) =="
"$BIN" eval --run "$RUN" --split train --episodes 5
echo
echo "== held-out morphologies, zero-shot (10 episodes each) =="
"$BIN" eval --run "$RUN" --split test --episodes 10
