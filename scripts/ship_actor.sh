#!/usr/bin/env bash
# Copies a run's actor and the small files that say how it was made into a pretrained/ folder,
# with a manifest.json: the command, seed, commit, budget and the actor's checksum.
#   scripts/ship_actor.sh RUN_DIR DEST_DIR "the anymorph command that made RUN_DIR" [COMMIT]
# COMMIT defaults to the current HEAD; name the commit whose binary trained the run.
set -euo pipefail
[ $# -ge 3 ] || { echo "usage: $0 RUN_DIR DEST_DIR COMMAND [COMMIT]" >&2; exit 2; }
run=$1 dest=$2 command=$3
commit=${4:-$(git -C "$(dirname "$0")/.." rev-parse HEAD)}
for f in actor.safetensors config.toml config.json log.csv; do
  [ -f "$run/$f" ] || { echo "ship_actor: $run/$f is missing" >&2; exit 1; }
done
mkdir -p "$dest"
cp "$run/actor.safetensors" "$run/config.toml" "$run/config.json" "$run/log.csv" "$dest/"
last=$(tail -n 1 "$run/log.csv")
header=$(head -n 1 "$run/log.csv")
col() { echo "$header" | tr ',' '\n' | grep -n -x "$1" | cut -d: -f1; }
steps=$(echo "$last" | cut -d, -f"$(col step)")
wall=$(echo "$last" | cut -d, -f"$(col wall_s)")
target=$(sed -n 's/^steps = //p' "$run/config.toml")
seed=$(sed -n 's/^seed = //p' "$run/config.toml")
threads=$(sed -n 's/^threads = //p' "$run/config.toml")
sha=$(sha256sum "$dest/actor.safetensors" | cut -d' ' -f1)
cat > "$dest/manifest.json" <<JSON
{
  "command": "$command",
  "seed": $seed,
  "threads": $threads,
  "commit": "$commit",
  "budget": {"env_steps": $steps, "target_steps": $target, "wall_seconds": $wall},
  "date": "$(date -u +%Y-%m-%d)",
  "machine": "$(nproc)-vCPU VM, $(uname -m)",
  "actor_sha256": "$sha",
  "reproduce": "anymorph train --config config.toml --steps $steps --out RUN (with the commit's binary; exact where $steps ends a collection round)"
}
JSON
echo "shipped $run -> $dest ($steps of $target steps, sha256 ${sha:0:16})"
