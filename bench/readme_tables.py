#!/usr/bin/env python3
"""The learning table's two summary tables, as the READMEs show them, from the cells' evaluations.

  python3 bench/readme_tables.py [ROOT]      # ROOT: bench/results/learning/bullet-restricted

Prints the top README's table (AnyMorph against the better baseline) and then the one of
bench/results/learning/README.md (every model, training and zero-shot rows). Each figure is read
from ROOT/<task>/<model>/seed*/eval_{train,test}_actor.json and ROOT/<task>/baselines/: a cell's
return is the mean over its split's bodies; over seeds, mean +- 95% Student t half-width, as on
the results page that `anymorph results` builds.
"""
import json
import math
import statistics
import sys
from pathlib import Path

TASKS = ["cheetahs", "walkers", "humanoids", "hoppers", "cheetah_walker_humanoids",
         "cheetah_walker_humanoid_hoppers"]
MODELS = {"anymorph": "AnyMorph", "amorpheus": "Amorpheus", "smp": "SMP"}
# Two-sided 95% quantiles of Student's t by degrees of freedom.
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
       9: 2.262, 10: 2.228}


def split_mean(path):
    """The mean over a split's bodies of an evaluation file, or None when there is none."""
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    if "overall_mean_return" in data:  # the figure the results page uses
        return data["overall_mean_return"]
    return statistics.mean(m["mean_return"] for m in data["morphs"])


def over_seeds(root, task, model, split):
    """(mean, 95% half-width, seeds) over the model's finished cells, or None."""
    values = []
    for cell in sorted((root / task / model).glob("seed*")):
        if not (cell / "eval_train_actor.json").is_file():
            continue  # not finished
        v = split_mean(cell / f"eval_{split}_actor.json")
        if v is not None:
            values.append(v)
    if not values:
        return None
    if len(values) == 1:
        return values[0], math.nan, 1
    half = T95[len(values) - 1] * statistics.stdev(values) / math.sqrt(len(values))
    return statistics.mean(values), half, len(values)


def fmt(stat, bold=False, seeds=False):
    if stat is None:
        return "-"
    mean, half, n = stat
    s = f"{mean:.1f}" if math.isnan(half) else f"{mean:.1f} +- {half:.1f}"
    if bold:
        s = f"**{s}**"
    return f"{s} ({n})" if seeds else s


def main():
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "bench/results/learning/bullet-restricted")
    if not root.is_dir():
        sys.exit(f"{root}: no such folder")
    rows = {}
    for task in TASKS:
        if not (root / task).is_dir():
            continue
        stats = {m: {s: over_seeds(root, task, m, s) for s in ("train", "test")} for m in MODELS}
        base = {p: {s: split_mean(root / task / "baselines" / f"eval_{s}_{p}.json")
                    for s in ("train", "test")} for p in ("random", "zero")}
        rows[task] = (stats, base)

    print("| task | AnyMorph, training | best baseline, training | AnyMorph, zero-shot | "
          "SMP, zero-shot | zero policy, zero-shot |")
    print("|---|---|---|---|---|---|")
    for task, (stats, base) in rows.items():
        any_tr = stats["anymorph"]["train"]
        baselines = [m for m in ("amorpheus", "smp") if stats[m]["train"]]
        best = max(baselines, key=lambda m: stats[m]["train"][0]) if baselines else None
        best_tr = stats[best]["train"] if best else None
        lead = bool(any_tr) and (best_tr is None or any_tr[0] >= best_tr[0])
        cells = [fmt(any_tr, bold=lead, seeds=True),
                 f"{MODELS[best]} {fmt(best_tr, bold=not lead, seeds=True)}" if best else "-"]
        any_zs, smp_zs, zero = stats["anymorph"]["test"], stats["smp"]["test"], base["zero"]["test"]
        if any_zs is None and smp_zs is None and zero is None:
            cells += [f"(no held-out {task})", "", ""]
        else:
            zs_lead = bool(any_zs) and (smp_zs is None or any_zs[0] >= smp_zs[0])
            cells += [fmt(any_zs, bold=zs_lead), fmt(smp_zs, bold=bool(smp_zs) and not zs_lead),
                      "-" if zero is None else f"{zero:.1f}"]
        line = f"| {task} | " + " | ".join(cells) + " |"
        print(line.replace("|  |", "| |").replace("|  |", "| |"))  # empty cells as "| |"

    print()
    print("| task | AnyMorph | Amorpheus | SMP | random / zero |")
    print("|---|---|---|---|---|")
    for task, (stats, base) in rows.items():
        for split, name in (("train", "training"), ("test", "zero-shot")):
            present = {m: stats[m][split] for m in MODELS if stats[m][split]}
            if not present:
                continue
            top = max(present, key=lambda m: present[m][0])
            cells = [fmt(stats[m][split], bold=(m == top), seeds=(split == "train"))
                     for m in MODELS]
            r, z = base["random"][split], base["zero"][split]
            cells.append(f"{'-' if r is None else f'{r:.1f}'} / {'-' if z is None else f'{z:.1f}'}")
            print(f"| {task}, {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
