#!/usr/bin/env python3
"""How far a learned gait carries: every gait a table cell walks, tried on length variants of its body.

For each cell under TASK_DIR (e.g. bench/results/learning/bullet-restricted/walkers/<model>/seed<k>)
and each training body on which the cell's actor stays up at least --min-steps on average
(its eval_train_actor.json), the actor is evaluated on --count length variants of that body at
each --spreads value (`anymorph morph lengths`, every limb scaled by U(1 - s, 1 + s)), and the
mean episode length per variant is printed as one markdown table row. The held-out bodies are
not used. Run it with the binary that trained the cells or any later one: evaluation is
deterministic for a seed. A variant's episode ends by limits derived from its stand height
(`anymorph morph show`), which for walker_4_main sit higher than the benchmark's own, so the
last column gives the lower z limit of the body and of its variants.

  python3 bench/gait_robustness.py bench/results/learning/bullet-restricted/walkers \
      --bin build/tools/anymorph > gait_robustness.md

--lengths prints instead how long each cell stays up on every training and held-out body, beside
the zero policy (the task's baselines/), from the evaluation files alone.
"""
import argparse
import glob
import json
import os
import subprocess
import sys
import tempfile


def mean(xs):
    return sum(xs) / len(xs)


def run(cmd):
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"gait_robustness: {' '.join(cmd)} failed ({done.returncode}): {done.stderr.strip()}")
    return done.stdout


def z_lo(binary, body):
    z = json.loads(run([binary, "morph", "show", "--json", body]))["episode"]["z_lo"]
    return "none" if z is None else f"{z:.3f}"


def steps_per_body(path):
    with open(path) as f:
        return {m["morph"]: mean(m["lengths"]) for m in json.load(f)["morphs"]}


def print_lengths(task_dir, cells):
    zero = {}
    for split in ("train", "test"):  # a task may have no held-out bodies (hoppers)
        path = os.path.join(task_dir, "baselines", f"eval_{split}_zero.json")
        if split == "train" or os.path.isfile(path):
            zero.update(steps_per_body(path))
    bodies = list(zero)
    print("| cell | " + " | ".join(bodies) + " |")
    print("|---|" + "---|" * len(bodies))
    print("| zero policy | " + " | ".join(f"{zero[b]:.0f}" for b in bodies) + " |")
    for cell in cells:
        steps = steps_per_body(os.path.join(cell, "eval_train_actor.json"))
        test = os.path.join(cell, "eval_test_actor.json")
        if os.path.isfile(test):
            steps.update(steps_per_body(test))
        print(f"| {os.path.relpath(cell, task_dir)} | " + " | ".join(
            f"{steps[b]:.0f}" if b in steps else "" for b in bodies) + " |")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("task_dir", help="a task's folder of the learning table (<model>/seed<k> cells)")
    p.add_argument("--bin", default="build/tools/anymorph", help="the anymorph binary")
    p.add_argument("--spreads", default="0.05,0.1,0.2", help="largest relative length changes")
    p.add_argument("--count", type=int, default=5, help="variants per body and spread")
    p.add_argument("--seed", type=int, default=1, help="seed of the variants")
    p.add_argument("--episodes", type=int, default=5, help="episodes per variant")
    p.add_argument("--min-steps", type=float, default=900, help="mean episode length that counts as a gait")
    p.add_argument("--lengths", action="store_true", help="print steps per episode per body instead")
    a = p.parse_args()
    spreads = [s.strip() for s in a.spreads.split(",") if s.strip()]
    cells = sorted(glob.glob(os.path.join(a.task_dir, "*", "seed*")))
    cells = [c for c in cells if os.path.isfile(os.path.join(c, "eval_train_actor.json"))]
    if not cells:
        sys.exit(f"gait_robustness: no evaluated cell (<model>/seed<k>/eval_train_actor.json) under {a.task_dir}")
    if a.lengths:
        print_lengths(a.task_dir, cells)
        return

    print("| cell | body | return, nominal (steps) | " + " | ".join(
        f"+-{float(s):.0%}: steps per variant (mean return)" for s in spreads) +
        " | lower z limit: body / variants |")
    print("|---|---|---|" + "---|" * len(spreads) + "---|")
    with tempfile.TemporaryDirectory(prefix="gait-robustness-") as tmp:
        variants = {}  # (body, spread) -> MJCF paths, made once
        for cell in cells:
            with open(os.path.join(cell, "eval_train_actor.json")) as f:
                train = json.load(f)
            for m in train["morphs"]:
                steps = mean(m["lengths"])
                if steps < a.min_steps:
                    continue
                body = m["morph"]
                row = [os.path.relpath(cell, a.task_dir), body, f"{m['mean_return']:.1f} ({steps:.0f})"]
                for s in spreads:
                    if (body, s) not in variants:
                        out = os.path.join(tmp, f"{body}-{s}")
                        run([a.bin, "morph", "lengths", "--from", body, "--count", str(a.count),
                             "--seed", str(a.seed), "--spread", s, "--out", out])
                        variants[(body, s)] = sorted(glob.glob(os.path.join(out, "*.xml")))
                    ev = json.loads(run([a.bin, "eval", "--weights", os.path.join(cell, "actor.safetensors"),
                                         "--morphs", *variants[(body, s)], "--episodes", str(a.episodes),
                                         "--threads", "1", "--json"]))
                    lengths = [mean(v["lengths"]) for v in ev["morphs"]]
                    returns = [v["mean_return"] for v in ev["morphs"]]
                    row.append(" ".join(f"{x:.0f}" for x in lengths) + f" ({mean(returns):.1f})")
                limits = sorted({z_lo(a.bin, v) for s in spreads for v in variants[(body, s)]})
                row.append(f"{z_lo(a.bin, body)} / {limits[0]}-{limits[-1]}")
                print("| " + " | ".join(row) + " |", flush=True)


if __name__ == "__main__":
    main()
