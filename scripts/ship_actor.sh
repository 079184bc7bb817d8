#!/usr/bin/env bash
# Copies a run's actor and the small files that say how it was made into a pretrained/ folder,
# with a manifest.json: the command, seed, commit, budget, physics, observation layout, the
# run's evaluation (from an `anymorph experiment` cell's eval_*_actor.json, when there) and the
# actor's checksum. tests/python/test_pretrained.py checks every shipped manifest against its files.
#   scripts/ship_actor.sh RUN_DIR DEST_DIR "the anymorph command that made RUN_DIR" [COMMIT]
# COMMIT (any name git resolves) defaults to HEAD; name the commit whose binary trained the run.
# SELECTION="why this run" and NOTE="how it was run" add those fields to the manifest.
# ACTOR=actor_best_val.safetensors ships the actor a --validation run kept at its best validation
# return (early stopping) instead of its last one; the manifest then gives that step and return.
set -euo pipefail
[ $# -ge 3 ] || { echo "usage: $0 RUN_DIR DEST_DIR COMMAND [COMMIT]" >&2; exit 2; }
run=$1 dest=$2 command=$3
commit=$(git -C "$(dirname "$0")/.." rev-parse "${4:-HEAD}")
actor=${ACTOR:-actor.safetensors}
for f in "$actor" config.toml config.json log.csv; do
  [ -f "$run/$f" ] || { echo "ship_actor: $run/$f is missing" >&2; exit 1; }
done
REPO=$(cd "$(dirname "$0")/.." && pwd) RUN=$run DEST=$dest ACTOR=$actor COMMAND=$command COMMIT=$commit MACHINE="$(nproc)-vCPU VM, $(uname -m)" \
  python3 - <<'PY'
import csv, datetime, hashlib, json, os, pathlib, shutil, tomllib

run, dest = pathlib.Path(os.environ["RUN"]), pathlib.Path(os.environ["DEST"])
actor = os.environ["ACTOR"]
if actor not in ("actor.safetensors", "actor_best_val.safetensors"):
    raise SystemExit(f"ship_actor: ACTOR must be actor.safetensors or actor_best_val.safetensors, "
                     f"not {actor}")
best_val = actor == "actor_best_val.safetensors"
config = tomllib.loads((run / "config.toml").read_text())
with open(run / "log.csv", newline="") as f:
    rows = list(csv.DictReader(f))
if not rows:
    raise SystemExit(f"ship_actor: {run}/log.csv has no rounds")
steps = int(float(rows[-1]["step"]))
physics = {"bullet": "bullet (calibrated against MuJoCo, docs/physics.md)"}.get(
    config["physics"], config["physics"])
manifest = {
    "command": os.environ["COMMAND"],
    "seed": config["seed"],
    "threads": config["threads"],
    "commit": os.environ["COMMIT"],
    "budget": {"env_steps": steps, "target_steps": config["steps"],
               "wall_seconds": float(rows[-1]["wall_s"])},
    "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d"),
    "machine": os.environ["MACHINE"],
    "actor_sha256": hashlib.sha256((run / actor).read_bytes()).hexdigest(),
    "reproduce": f"anymorph train --config config.toml --steps {steps} --out RUN (with the "
                 f"commit's binary; exact where {steps} ends a collection round)"
                 + ("; the actor is RUN/actor_best_val.safetensors" if best_val else ""),
    "physics": physics,
    "observation": f"{config['observation']} (docs/benchmark.md, Observations)",
}
if best_val:
    with open(run / "validation.csv", newline="") as f:
        vrows = [r for r in csv.DictReader(f) if r["best"] == "1"]
    if not vrows:
        raise SystemExit(f"ship_actor: {run}/validation.csv has no best row")
    # Bodies given as paths inside this repository are recorded relative to its root, where a
    # clone finds them; config.toml keeps the paths the run was given.
    repo = pathlib.Path(os.environ["REPO"])
    bodies = [str(pathlib.Path(b).relative_to(repo)) if pathlib.Path(b).is_absolute()
              and pathlib.Path(b).is_relative_to(repo) else b for b in config["validation"]]
    manifest["validation"] = {
        "bodies": bodies, "best_step": int(float(vrows[-1]["step"])),
        "best_return": round(float(vrows[-1]["mean_return"]), 1),
        "how": "the actor kept at the best mean return on the validation bodies, which the run "
               "did not train on (anymorph train --validation)"}
evaluation = {}
for split in ("validation", "train", "test"):
    path = run / f"eval_{split}_{'best_val' if best_val else 'actor'}.json"
    if path.exists():
        evaluation[split] = round(json.loads(path.read_text())["overall_mean_return"], 1)
if evaluation:
    evaluation["how"] = ("anymorph experiment's cell evaluation: 10 deterministic 1000-step "
                         "episodes per body, mean over bodies")
    manifest["evaluation"] = evaluation
for key in ("note", "selection"):
    if os.environ.get(key.upper()):
        manifest[key] = os.environ[key.upper()]
# Files are written only once the manifest is whole, so a bad run leaves DEST as it was.
dest.mkdir(parents=True, exist_ok=True)
shutil.copy(run / actor, dest / "actor.safetensors")
for name in ("config.toml", "config.json", "log.csv") + (("validation.csv",) if best_val else ()):
    shutil.copy(run / name, dest / name)
if (run / "sessions.csv").exists():  # runs since 2026-12-24 name their binaries' commits
    shutil.copy(run / "sessions.csv", dest / "sessions.csv")
(dest / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
print(f"shipped {run} -> {dest} ({steps} of {config['steps']} steps, "
      f"sha256 {manifest['actor_sha256'][:16]})")
PY
