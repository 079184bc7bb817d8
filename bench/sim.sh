#!/usr/bin/env bash
# Physics steps per second, one thread, per family template: anymorph (Bullet) against MuJoCo
# 2.2.2 (the mjbench anchor of docs/performance.md, built from $SHARED/tools/mjbench.c), measured
# alternately in the same run; medians over ROUNDS.
# usage: bench/sim.sh   (env: ANYMORPH_BIN, ANYMORPH_SHARED_DIR, ROUNDS, STEPS, MJ_SECONDS, MJBENCH)
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
BIN=${ANYMORPH_BIN:-$ROOT/build/tools/anymorph}
SHARED=${ANYMORPH_SHARED_DIR:-$ROOT/../shared}
MJBENCH=${MJBENCH:-/tmp/mjbench}
ROUNDS=${ROUNDS:-5}
STEPS=${STEPS:-5000}  # env steps per anymorph round
MJ_SECONDS=${MJ_SECONDS:-20}  # simulated seconds per mjbench round (the anchor's 20; the cheetah's 20 s are 2,000 steps)

[ -x "$BIN" ] || { echo "no anymorph binary at $BIN (set ANYMORPH_BIN)" >&2; exit 1; }
if [ ! -x "$MJBENCH" ]; then
  gcc -O2 -o "$MJBENCH" "$SHARED/tools/mjbench.c" -lmujoco ||
    { echo "building mjbench needs MuJoCo: apt-get install -y libmujoco-dev" >&2; exit 1; }
fi
median() { tr ' ' '\n' | grep . | sort -g | awk '{a[NR]=$1} END {print (NR%2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }

echo "| family | template | timestep | anymorph physics steps/s | MuJoCo 2.2.2 physics steps/s | ratio | anymorph env steps/s |"
echo "|---|---|---|---|---|---|---|"
for t in cheetah_7_full walker_7_main humanoid_2d_9_full hopper_5; do
  ours="" mj="" envs="" ts=""
  for _ in $(seq "$ROUNDS"); do
    mj+=" $("$MJBENCH" "$SHARED/reference/templates/$t.xml" "$MJ_SECONDS" | sed -n 's/.*physics_steps_per_s=\([0-9.]*\).*/\1/p')"
    line=$("$BIN" bench sim --morph "$t" --steps "$STEPS" --json)
    ours+=" $(sed -n 's/.*"physics_steps_per_s":\([0-9.]*\).*/\1/p' <<<"$line")"
    envs+=" $(sed -n 's/.*"env_steps_per_s":\([0-9.]*\).*/\1/p' <<<"$line")"
    ts=$(sed -n 's/.*"timestep":\([0-9.e-]*\).*/\1/p' <<<"$line")
  done
  o=$(median <<<"$ours") m=$(median <<<"$mj") e=$(median <<<"$envs")
  printf "| %s | %s | %s | %.0f | %.0f | %.2f | %.0f |\n" "${t%%_*}" "$t" "$ts" "$o" "$m" "$(awk -v a="$o" -v b="$m" 'BEGIN{print a/b}')" "$e"
done
