"""scripts/main_job.sh at a tiny budget: it finishes, writes its pictures, and its last line is
the JSON object the issue fixes (zero-shot summary per family, the training, the seconds). It
also refuses to reuse a run of another budget left in OUT/train. Whether the numbers show
learning is the benchmark's job (bench/results/learning/), not this test's."""

import json
import math
import os
import subprocess

from conftest import BIN, SOURCE_DIR


def main_job(out, steps):
    env = dict(os.environ, BIN=BIN, OUT=str(out), STEPS=str(steps), EPISODES="1", THREADS="1")
    return subprocess.run(["bash", str(SOURCE_DIR / "scripts" / "main_job.sh")],
                          capture_output=True, text=True, env=env)


def check_summary(summary, where):
    assert set(summary) == {"actor", "random", "zero"}, where
    for policy, stats in summary.items():
        assert set(stats) >= {"mean", "ci95"}, f"{where}.{policy}"
        assert math.isfinite(stats["mean"]) and math.isfinite(stats["ci95"]), f"{where}.{policy}"


def test_main_job_prints_its_json_and_pictures(tmp_path):
    out = tmp_path / "job"
    r = main_job(out, 300)
    assert r.returncode == 0, r.stdout + r.stderr
    last = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(last["zero_shot"]) == {"cheetah", "walker", "humanoid"}
    for family, summary in last["zero_shot"].items():
        check_summary(summary, family)
    check_summary(last["training"]["humanoid_2d_9_full"], "training")
    assert last["seconds"] >= 0
    for png in ["plots/training_curves.png", "zero_shot_cheetah_6_front.png",
                "zero_shot_walker_6_main.png"]:
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
        assert str(out / png) in r.stdout, f"the job does not say where {png} is"

    # Run again with another budget: the 300-step run in OUT/train is not this job's.
    r2 = main_job(out, 400)
    assert r2.returncode != 0
    assert f"{out}/train holds another run" in r2.stderr
    assert (out / "train" / "checkpoint.bin").exists(), "the other run must be left in place"
