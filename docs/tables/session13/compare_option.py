"""Compare a study's results.csv with a reference run of the same trials, trial by trial.

    python docs/tables/session13/compare_option.py NEW_CSV [REFERENCE_CSV]

REFERENCE_CSV defaults to session 13's Table II rows (runs/table2.toml, the planner's
defaults). Trials are paired on (predictor, world, size, budget, layout, seed). Prints, per
method and size: mean team coverage in both and the mean difference with its paired Wilcoxon
signed-rank p (uncorrected), then robots rolled over and given up in each run and the trials
whose coverage moved most.
"""

import csv
import sys

import numpy as np
from scipy.stats import wilcoxon

REFERENCE = "docs/tables/session13/table2_results.csv"
KEY = ("predictor", "world", "size", "budget", "layout", "seed")


def load(path: str) -> dict[tuple, dict]:
    return {tuple(r[k] for k in KEY): r for r in csv.DictReader(open(path))}


def main() -> None:
    new = load(sys.argv[1])
    ref = load(sys.argv[2] if len(sys.argv) > 2 else REFERENCE)
    keys = [k for k in new if k in ref and new[k]["status"] == ref[k]["status"] == "ok"]
    print(f"{len(keys)} paired trials")
    groups: dict[tuple, list] = {}
    for k in keys:
        groups.setdefault((k[0], k[2]), []).append(k)
    for (method, size), ks in sorted(groups.items()):
        a = np.array([float(new[k]["team_coverage"]) for k in ks])
        b = np.array([float(ref[k]["team_coverage"]) for k in ks])
        p = wilcoxon(a, b).pvalue if np.any(a != b) else 1.0
        print(f"{method:>11} {size}: new {a.mean():.2f} ref {b.mean():.2f} "
              f"diff {np.mean(a - b):+.2f} (n={len(ks)}, p={p:.3g}, {int(np.sum(a != b))} moved)")
    a = np.array([float(new[k]["team_coverage"]) for k in keys])
    b = np.array([float(ref[k]["team_coverage"]) for k in keys])
    p = wilcoxon(a, b).pvalue if np.any(a != b) else 1.0
    print(f"all: diff {np.mean(a - b):+.2f} (n={len(keys)}, p={p:.3g})")
    for col in ("robots_tipped", "robots_gave_up"):
        tn = sum(int(new[k][col]) for k in keys)
        tr = sum(int(ref[k][col]) for k in keys)
        print(f"{col}: new {tn} in {sum(int(new[k][col]) > 0 for k in keys)} trials, "
              f"ref {tr} in {sum(int(ref[k][col]) > 0 for k in keys)} trials")
    def delta(k: tuple) -> float:
        return float(new[k]["team_coverage"]) - float(ref[k]["team_coverage"])

    moved = sorted(keys, key=delta)
    for k in moved[:3] + moved[-3:]:
        print(f"  {new[k]['trial']}: {delta(k):+.2f} (tipped {ref[k]['robots_tipped']} -> "
              f"{new[k]['robots_tipped']})")


if __name__ == "__main__":
    main()
