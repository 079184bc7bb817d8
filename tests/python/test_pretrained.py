"""The shipped actors (pretrained/<task>/): each manifest names the command, seed, commit and
budget that made its actor, and agrees with the files beside it (checksum, config, log); and
scripts/ship_actor.sh writes such a manifest for a fresh run."""

import csv
import hashlib
import json
import os
import re
import subprocess
import tomllib

import pytest

from conftest import BIN, PRETRAINED, SOURCE_DIR

SHIPPED = sorted(p.parent for p in PRETRAINED.glob("*/actor.safetensors"))


def check_manifest(folder):
    manifest = json.loads((folder / "manifest.json").read_text())
    for key in ["command", "seed", "threads", "commit", "budget", "date", "actor_sha256",
                "reproduce", "physics", "observation"]:
        assert key in manifest, f"{folder}/manifest.json has no {key}"
    assert manifest["command"].startswith("anymorph "), manifest["command"]
    assert re.fullmatch("[0-9a-f]{40}", manifest["commit"]), manifest["commit"]
    sha = hashlib.sha256((folder / "actor.safetensors").read_bytes()).hexdigest()
    assert manifest["actor_sha256"] == sha, f"{folder}: the actor is not the one the manifest names"

    config = tomllib.loads((folder / "config.toml").read_text())
    assert manifest["seed"] == config["seed"]
    assert manifest["threads"] == config["threads"]
    assert manifest["budget"]["target_steps"] == config["steps"]
    assert manifest["physics"].split()[0] == config["physics"]
    assert manifest["observation"].split()[0] == config["observation"]
    with open(folder / "log.csv", newline="") as f:
        last = list(csv.DictReader(f))[-1]
    assert manifest["budget"]["env_steps"] == int(float(last["step"]))
    assert manifest["budget"]["wall_seconds"] == pytest.approx(float(last["wall_s"]))
    if "validation" in manifest:  # an early-stopped actor: its step is the best validation row's
        with open(folder / "validation.csv", newline="") as f:
            best = [r for r in csv.DictReader(f) if r["best"] == "1"][-1]
        assert manifest["validation"]["best_step"] == int(float(best["step"]))
        # Each body is the run's, or its path inside this repository, where a clone finds it.
        assert len(manifest["validation"]["bodies"]) == len(config["validation"])
        for shipped, given in zip(manifest["validation"]["bodies"], config["validation"]):
            assert shipped == given or (given.endswith("/" + shipped)
                                        and (SOURCE_DIR / shipped).is_file()), (shipped, given)
    return manifest


def test_every_family_of_the_main_job_ships_an_actor():
    assert {p.name for p in SHIPPED} >= {"cheetahs", "walkers", "humanoids"}


@pytest.mark.parametrize("folder", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_manifest_matches_its_files(folder):
    manifest = check_manifest(folder)
    assert manifest["budget"]["env_steps"] >= manifest["budget"]["target_steps"], \
        f"{folder}: a shipped actor finishes its budget"
    assert "train" in manifest["evaluation"] and "test" in manifest["evaluation"]


def test_ship_actor_writes_a_manifest_that_matches(tmp_path):
    run = tmp_path / "run"
    subprocess.run([BIN, "train", "--morphs", "cheetah_2_back", "--steps", "300", "--threads", "1",
                    "--seed", "3", "--quiet", "--out", str(run)], check=True, capture_output=True)
    dest = tmp_path / "shipped"
    command = f"anymorph train --morphs cheetah_2_back --steps 300 --seed 3 --out {run}"
    env = dict(os.environ, SELECTION="the only run")
    r = subprocess.run(["bash", str(SOURCE_DIR / "scripts" / "ship_actor.sh"), str(run), str(dest),
                        command, "0" * 40], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    manifest = check_manifest(dest)
    assert manifest["command"] == command and manifest["seed"] == 3
    assert manifest["commit"] == "0" * 40 and manifest["selection"] == "the only run"
    assert "evaluation" not in manifest, "a run without cell evaluations has none to record"

    # A run whose log has no rounds is refused, and the actor already shipped stays as it was.
    before = {f.name: f.read_bytes() for f in dest.iterdir()}
    log = (run / "log.csv").read_text()
    (run / "log.csv").write_text(log.splitlines()[0] + "\n")
    r = subprocess.run(["bash", str(SOURCE_DIR / "scripts" / "ship_actor.sh"), str(run), str(dest),
                        command], capture_output=True, text=True)
    assert r.returncode != 0 and "log.csv has no rounds" in r.stderr
    assert {f.name: f.read_bytes() for f in dest.iterdir()} == before

    # A run without its log is refused by name, and nothing is shipped.
    (run / "log.csv").unlink()
    r = subprocess.run(["bash", str(SOURCE_DIR / "scripts" / "ship_actor.sh"), str(run),
                        str(tmp_path / "other"), command], capture_output=True, text=True)
    assert r.returncode != 0 and f"{run}/log.csv is missing" in r.stderr
    assert not (tmp_path / "other").exists()


def test_ship_actor_ships_the_best_on_validation_actor(tmp_path):
    run = tmp_path / "run"
    subprocess.run([BIN, "train", "--morphs", "walker_2_main", "--validation", "walker_3_main",
                    "--validation-every", "100", "--steps", "300", "--threads", "1", "--seed", "3",
                    "--quiet", "--out", str(run)], check=True, capture_output=True)
    dest = tmp_path / "shipped"
    env = dict(os.environ, ACTOR="actor_best_val.safetensors")
    r = subprocess.run(["bash", str(SOURCE_DIR / "scripts" / "ship_actor.sh"), str(run), str(dest),
                        "anymorph train ...", "0" * 40], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    manifest = check_manifest(dest)
    assert (dest / "actor.safetensors").read_bytes() == \
        (run / "actor_best_val.safetensors").read_bytes()
    assert manifest["validation"]["bodies"] == ["walker_3_main"]
    assert "actor_best_val.safetensors" in manifest["reproduce"]
    # The run's record of which binary trained it travels with the actor.
    sessions = (dest / "sessions.csv").read_text().splitlines()
    assert sessions[0] == "start_step,commit,started_utc" and sessions[1].startswith("0,")
    assert sessions == (run / "sessions.csv").read_text().splitlines()

    # Any other file name is refused.
    env["ACTOR"] = "checkpoint.bin"
    r = subprocess.run(["bash", str(SOURCE_DIR / "scripts" / "ship_actor.sh"), str(run),
                        str(tmp_path / "other"), "anymorph train ..."], capture_output=True,
                       text=True, env=env)
    assert r.returncode != 0 and "ACTOR must be" in r.stderr
    assert not (tmp_path / "other").exists()
