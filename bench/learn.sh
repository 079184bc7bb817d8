#!/usr/bin/env bash
# Learning benchmark (not a CI test): trains the small preset on one cheetah and on the cheetahs
# task, both at once (one thread each), for MINUTES of wall time each, then evaluates the trained
# actor, a uniform random policy and the zero policy the same way (deterministic episodes, same
# seeds) on the training bodies and the held-out ones. Writes REPORT (default
# bench/results/DATE-learning.md, DATE today in UTC).
#   MINUTES=50 STEPS=1000000 LR=3e-4 TAU=0.005 BATCH=64 CRITIC=amorpheus bench/learn.sh
# MODEL picks the family (anymorph, amorpheus, smp), ORDER the update order (sequential as
# docs/method.md, TD3, or interleaved), RUNS which of the two runs ("cheetah cheetahs") to do;
# EVAL_ONLY=1 skips training and evaluates the runs already in OUT.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-build/tools/anymorph}
OUT=${OUT:-runs/learn}
MINUTES=${MINUTES:-50}
STEPS=${STEPS:-1000000}
EPISODES=${EPISODES:-5}
LR=${LR:-3e-4}
TAU=${TAU:-0.005}
CRITIC=${CRITIC:-}   # empty: the token critic (docs/method.md); amorpheus: the authors' limb critic
BATCH=${BATCH:-64}
MODEL=${MODEL:-anymorph}
ORDER=${ORDER:-sequential}
RUNS=${RUNS:-cheetah cheetahs}
COMMON=(--model "$MODEL" --update-order "$ORDER" --preset small --steps "$STEPS" --start-steps 5000 --threads 1 --seed 0 --quiet --lr "$LR" --tau "$TAU" --batch-size "$BATCH" --critic "$CRITIC"
        --checkpoint-every 10000 --max-minutes "$MINUTES")
mkdir -p "$OUT"
run() {  # name, train flags...
  local name=$1; shift
  if [ -f "$OUT/$name/checkpoint.bin" ]; then
    "$BIN" train --resume --out "$OUT/$name" --max-minutes "$MINUTES" --quiet
  else
    "$BIN" train "$@" "${COMMON[@]}" --out "$OUT/$name"
  fi
}
for name in $RUNS; do
  [ "${EVAL_ONLY:-0}" = 1 ] && break
  case $name in
    cheetah) run cheetah --morphs cheetah_7_full > "$OUT/cheetah.train.txt" 2>&1 & ;;
    cheetahs) run cheetahs --task cheetahs > "$OUT/cheetahs.train.txt" 2>&1 & ;;
    *) echo "unknown run '$name' (cheetah or cheetahs)" >&2; exit 2 ;;
  esac
done
wait

report=${REPORT:-bench/results/$(date -u +%Y-%m-%d)-learning.md}
{
  echo "# Learning benchmark: $(date -u +%Y-%m-%d), $MINUTES min or $STEPS steps per run, small preset"
  echo
  echo "Command: \`MINUTES=$MINUTES STEPS=$STEPS LR=$LR TAU=$TAU BATCH=$BATCH MODEL=$MODEL CRITIC=$CRITIC ORDER=$ORDER RUNS=\"$RUNS\" bench/learn.sh\` (other TD3 settings as docs/method.md, start steps 5000); $EPISODES deterministic episodes per body."
  for name in $RUNS; do
    if [ ! -f "$OUT/$name/actor.safetensors" ]; then
      echo; echo "## $name: no checkpoint yet (the run did not finish a collection round)"; continue
    fi
    steps=$(tail -n 1 "$OUT/$name/log.csv" | cut -d, -f1)
    echo
    echo "## $name ($steps environment steps)"
    echo
    echo '| split | policy | mean return | 95% CI (over bodies) |'
    echo '|---|---|---|---|'
    splits="train"; [ "$name" = cheetahs ] && splits="train test"
    for split in $splits; do
      for pol in actor random zero; do
        "$BIN" eval --run "$OUT/$name" --split "$split" --policy "$pol" --episodes "$EPISODES" \
          --threads 2 --json > "$OUT/$name/eval_${split}_${pol}.stdout"
        python3 - "$OUT/$name/eval_${split}_${pol}.stdout" "$split" "$pol" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
print(f"| {sys.argv[2]} | {sys.argv[3]} | {d['overall_mean_return']:.1f} | {d['overall_ci95']:.1f} |")
PY
      done
    done
    for split in $splits; do
      echo
      echo "Per body, $split split (actor / random / zero, mean +- 95% CI over episodes):"
      echo
      python3 - "$OUT/$name" "$split" <<'PY'
import json, sys
d = {p: json.load(open(f"{sys.argv[1]}/eval_{sys.argv[2]}_{p}.stdout")) for p in ("actor", "random", "zero")}
for i, m in enumerate(d["actor"]["morphs"]):
    cells = [f"{d[p]['morphs'][i]['mean_return']:.1f} +- {d[p]['morphs'][i]['ci95']:.1f}" for p in d]
    print(f"- {m['morph']}: " + " / ".join(cells))
PY
    done
    echo
    echo "Learning curve (mean training return per collection round, every ~10th row):"
    echo
    echo '```'
    awk -F, 'NR==1{for(i=1;i<=NF;i++) if($i=="mean_return") c=i; print "step,mean_return,critic_loss,updates_per_s"; next}
             {rows[NR]=$1","$c","$(c+1)","$(c+5)} END{n=NR-1; k=int(n/10); if(k<1)k=1; for(i=2;i<=NR;i++) if((i-2)%k==0||i==NR) print rows[i]}' "$OUT/$name/log.csv"
    echo '```'
  done
} > "$report"
cat "$report"
