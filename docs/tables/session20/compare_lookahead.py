"""Set session 20's lookahead_observed rows beside the defaults, trial by trial: efficiency,
coverage and robots rolled over.

    cd docs/tables/session20
    python compare_lookahead.py lookahead_observed.csv
    python compare_lookahead.py lookahead_observed_check.csv

The defaults are session 15's rows of the same trials (seeds 0-3) or, when the file has them,
its own rows at lookahead_observed 0.5 (= the default lookahead, so the default steering);
session 19's plain lookahead 0.8 is shown where it ran (seeds 0-3).
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

from scipy.stats import wilcoxon

HERE = Path(__file__).resolve().parent
BASE = HERE.parent / "session15" / "efficiency_sparse.csv"
PLAIN = HERE.parent / "session19" / "lookahead_sparse.csv"
KEY = ("predictor", "size", "budget", "layout", "seed")


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return [r for r in csv.DictReader(f) if r["status"] == "ok"]


def by_key(items: list[dict[str, str]]) -> dict[tuple[str, ...], dict[str, str]]:
    return {tuple(r[k] for k in KEY): r for r in items}


def main(new_csv: str) -> None:
    base, plain = by_key(rows(BASE)), by_key(rows(PLAIN))
    new = rows(Path(new_csv))
    values = sorted({r["planner.lookahead_observed"] for r in new}, key=float)
    if "0.5" in values:
        base = by_key([r for r in new if r["planner.lookahead_observed"] == "0.5"])
        values.remove("0.5")
    print("| lookahead_observed | method | size | budget | n | efficiency default → new (p) "
          "| coverage Δ | plain 0.8 efficiency | rolled over default / plain 0.8 / new |")
    print("|---|---|---|---|---|---|---|---|---|")
    for value in values:
        mine = by_key([r for r in new if r["planner.lookahead_observed"] == value])
        cells = sorted({k[:3] for k in mine})
        for cell in cells:
            keys = [k for k in mine if k[:3] == cell and k in base]
            e0 = [float(base[k]["efficiency"]) for k in keys]
            e1 = [float(mine[k]["efficiency"]) for k in keys]
            c0 = [float(base[k]["team_coverage"]) for k in keys]
            c1 = [float(mine[k]["team_coverage"]) for k in keys]
            ep = [float(plain[k]["efficiency"]) for k in keys if k in plain]
            tip = [sum(int(d[k]["robots_tipped"]) for k in keys if k in d)
                   for d in (base, plain, mine)]
            diff = [b - a for a, b in zip(e0, e1, strict=True)]
            p = wilcoxon(diff).pvalue if any(diff) else 1.0
            n = len(keys)
            plain_s = f"{sum(ep) / len(ep):.2f}" if ep else "—"
            print(f"| {value} | {cell[0]} | {cell[1]} | {cell[2]} | {n} | "
                  f"{sum(e0) / n:.2f} → {sum(e1) / n:.2f} ({p:.2g}) | "
                  f"{(sum(c1) - sum(c0)) / n:+.2f} | {plain_s} | {tip[0]} / {tip[1]} / {tip[2]} |")


if __name__ == "__main__":
    main(sys.argv[1])
