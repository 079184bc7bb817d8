"""Rule 5 of the pre-registration: pair each rerun cell under cells/ with the value it replaces
(cells_before.csv) and compare the training returns.

Until all 60 cells have run it prints the pairs and the counts only, as the rules say. Once they
have, it adds the two-sided sign test and the mean difference, over all cells and per model, and
apart for the pairs whose old value came from glibc's tanhf.

    python3 compare.py            # from this folder
"""
import csv
import glob
import json
import os
from math import comb

HERE = os.path.dirname(os.path.abspath(__file__))
ALL_CELLS = 60


def sign_test(up, down):
    """Two-sided exact sign test; ties are left out before it is called."""
    n = up + down
    if n == 0:
        return 1.0
    k = min(up, down)
    tail = sum(comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2 * tail)


def main():
    before = {}
    with open(os.path.join(HERE, "cells_before.csv")) as f:
        for row in csv.DictReader(f):
            before[(row["task"], row["model"], row["seed"])] = row
    pairs = []
    for path in sorted(glob.glob(os.path.join(HERE, "cells/*/*/seed*/eval_train_actor.json"))):
        rel = os.path.relpath(path, os.path.join(HERE, "cells")).split(os.sep)
        key = (rel[0], rel[1], rel[2][len("seed"):])
        if key not in before:
            raise SystemExit(f"{path}: no cell {key} in cells_before.csv")
        with open(path) as f:
            new = json.load(f)["overall_mean_return"]
        old = float(before[key]["training"])
        pairs.append((key, old, new, before[key]["tanh"]))

    print("task,model,seed,before,after,old tanh")
    for (task, model, seed), old, new, tanh in pairs:
        print(f"{task},{model},{seed},{old:.1f},{new:.1f},{tanh}")

    def summary(label, chosen):
        up = sum(new > old for _, old, new, _ in chosen)
        down = sum(new < old for _, old, new, _ in chosen)
        line = f"{label}: {len(chosen)} pairs, {up} above, {down} below"
        if len(pairs) == ALL_CELLS and chosen:
            diff = sum(new - old for _, old, new, _ in chosen) / len(chosen)
            line += f", mean difference {diff:+.1f}, sign test p = {sign_test(up, down):.3f}"
        print(line)

    print()
    summary("all", pairs)
    for model in ("smp", "amorpheus", "anymorph"):
        summary(model, [p for p in pairs if p[0][1] == model])
    summary("old value from Eigen's tanh", [p for p in pairs if p[3] == "eigen"])
    summary("old value from glibc's tanhf", [p for p in pairs if p[3] == "glibc"])
    if len(pairs) < ALL_CELLS:
        print(f"\n{len(pairs)} of {ALL_CELLS} cells have run: counts only, no test yet.")


if __name__ == "__main__":
    main()
