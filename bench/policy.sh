#!/usr/bin/env bash
# Times the AnyMorph actor and one TD3 unit of work in PyTorch 1.13 (the anchor of
# docs/performance.md: $SHARED/tools/torch_ref.py, OpenBLAS, 1 thread) and in anymorph, back to
# back on this machine, and prints the ratio table. Needs: apt-get install python3-torch
# libopenblas0-pthread.
# Usage: bench/policy.sh [ROUNDS=1]   (env: BIN=path/to/anymorph, SHARED=path/to/shared,
#                                      THREADS="2 1" anymorph thread counts to run,
#                                      MATMUL="highest medium" anymorph matmul precisions: float
#                                      products, and bfloat16 operands with float accumulation)
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-build/tools/anymorph}
SHARED=${SHARED:-../shared}
THREADS=${THREADS:-"2 1"}
MATMUL=${MATMUL:-"highest medium"}
ROUNDS=${1:-1}
[ -x "$BIN" ] || { echo "policy.sh: $BIN not found (build first or set BIN)" >&2; exit 1; }
# Without OpenBLAS, PyTorch falls back to the reference BLAS and runs about 10x slower, which
# would inflate every ratio.
case "$(readlink -f /usr/lib/x86_64-linux-gnu/libblas.so.3 2>/dev/null)" in
  *openblas*) ;;
  *) echo "policy.sh: the active BLAS is not OpenBLAS; apt-get install libopenblas0-pthread" >&2
     exit 1 ;;
esac
TORCH=(env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE /usr/bin/python3 "$SHARED/tools/torch_ref.py")
log=$(mktemp)
trap 'rm -f "$log"' EXIT
# Each anchor measurement is followed at once by ours (the machine's speed drifts by tens of
# percent within minutes): PyTorch's actor timings, then ours; PyTorch's TD3 unit, then ours.
ours() {  # bench policy flags...
  for m in $MATMUL; do
    for t in $THREADS; do "$BIN" bench policy --json --threads "$t" --matmul-precision "$m" "$@" >>"$log"; done
  done
}
for r in $(seq "$ROUNDS"); do
  "${TORCH[@]}" time >>"$log"
  ours --no-td3
  "${TORCH[@]}" td3 >>"$log"
  ours --only td3
done
python3 - "$log" <<'PY'
import json, re, statistics, sys
torch = {"fwd": [], "fwdbwd": [], "fwd1": [], "td3": []}
ours, bf16, sync = {}, {}, []
for line in open(sys.argv[1]):
    if line.startswith("{"):
        j = json.loads(line)
        key = (j["threads"], j.get("matmul_precision", "highest"))
        bf16[key] = j.get("bf16", False)
        o = ours.setdefault(key, {"fwd": [], "fwdbwd": [], "fwd1": [], "td3": []})
        for k, key in (("fwd", "actor_fwd_b100_ms"), ("fwdbwd", "actor_fwdbwd_b100_ms"),
                       ("fwd1", "actor_fwd_b1_ms"), ("td3", "td3_unit_ms")):
            if j[key] is not None: o[k].append(j[key])
        if j.get("team_sync_us") is not None: sync.append(j["team_sync_us"])
        continue
    m = re.search(r"median_ms=([0-9.]+)", line)
    if not m: continue
    v = float(m.group(1))
    if "td3" in line: torch["td3"].append(v)
    elif "batch=1" in line: torch["fwd1"].append(v)
    elif "forward+backward" in line: torch["fwdbwd"].append(v)
    else: torch["fwd"].append(v)
names = {"fwd": "actor forward, batch 100", "fwdbwd": "actor forward+backward, batch 100",
         "fwd1": "actor forward, batch 1", "td3": "TD3 unit: 2 critic + 1 actor update, batch 100"}
med = lambda v: statistics.median(v) if v else float("nan")
threads = sorted(ours, key=lambda k: (k[1] != "highest", -k[0]))
label = lambda k: f"anymorph {k[0]} thr" + (
    "" if k[1] == "highest" else " bf16" if bf16[k] else " medium (no bf16 here)")
head = "| what | PyTorch 1.13 (1 thread) ms | " + " | ".join(
    f"{label(t)} ms | speed-up" for t in threads) + " |"
print(head)
print("|" + "---|" * (2 + 2 * len(threads)))
for k in ("fwd", "fwdbwd", "fwd1", "td3"):
    row = f"| {names[k]} | {med(torch[k]):.2f} |"
    for t in threads:
        a = med(ours[t][k])
        row += f" {a:.2f} | {med(torch[k]) / a:.1f}x |"
    print(row)
if sync:  # the batch-1 team's syncs follow where the VM's vCPUs sit (bench/cores_probe.cpp)
    print(f"\nOne sync of the batch-1 team: {min(sync):.3f}-{max(sync):.3f} us over {len(sync)} runs")
PY
