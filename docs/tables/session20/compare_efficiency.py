"""Efficiency against the sweep limit, session 15's defaults against session 20's, paired
trial by trial (oracle and npe, sparse world, every budget, seeds 0-3):

    python docs/tables/session20/compare_efficiency.py docs/tables/session20/efficiency_sparse.csv
"""

from __future__ import annotations

import csv
import sys

from scipy.stats import wilcoxon

BASE = "docs/tables/session15/efficiency_sparse.csv"
KEY = ("predictor", "size", "budget", "layout", "seed")


def load(path: str) -> dict[tuple[str, ...], dict[str, str]]:
    with open(path, newline="") as f:
        return {tuple(r[k] for k in KEY): r for r in csv.DictReader(f) if r["status"] == "ok"}


def main(path: str) -> None:
    old, new = load(BASE), load(path)
    print("| method | size | budget | n | efficiency default → new | p | coverage Δ "
          "| rolled over | gave up |")
    print("|---|---|---|---|---|---|---|---|---|")
    for m in ("oracle", "npe"):
        for s in ("15x15", "30x30"):
            for b in ("low", "medium", "high"):
                ks = [k for k in new if k[:3] == (m, s, b) and k in old]
                if not ks:
                    continue
                e0 = [float(old[k]["efficiency"]) for k in ks]
                e1 = [float(new[k]["efficiency"]) for k in ks]
                dc = [float(new[k]["team_coverage"]) - float(old[k]["team_coverage"]) for k in ks]
                d = [b1 - a0 for a0, b1 in zip(e0, e1, strict=True)]
                p = wilcoxon(d).pvalue if any(d) else 1.0
                tip = [sum(int(r[k]["robots_tipped"]) for k in ks) for r in (old, new)]
                gave = [sum(int(r[k]["robots_gave_up"]) for k in ks) for r in (old, new)]
                n = len(ks)
                print(f"| {m} | {s} | {b} | {n} | {sum(e0) / n:.2f} → {sum(e1) / n:.2f} | "
                      f"{p:.2g} | {sum(dc) / n:+.2f} | {tip[0]} → {tip[1]} | "
                      f"{gave[0]} → {gave[1]} |")


if __name__ == "__main__":
    main(sys.argv[1])
