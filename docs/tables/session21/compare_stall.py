"""Session 21: the sparse world's high budget with lookahead_observed 1.0 and stall_guard,
against the defaults and against lookahead_observed alone, trial by trial, on seeds 0-3 and
4-7 and pooled (efficiency against the sweep limit, robots rolled over and given up).

    python docs/tables/session21/compare_stall.py

Rows: seeds 0-3 defaults = docs/tables/session15/efficiency_sparse.csv, lookahead alone =
docs/tables/session20/efficiency_sparse.csv, both = efficiency_sparse.csv here; seeds 4-7
defaults and lookahead alone = docs/tables/session20/lookahead_observed_check.csv (its 0.5
and 1 rows; those 1 rows ran session 20's first rule, without the scan check), both =
stall_check.csv here.
"""

from __future__ import annotations

import csv
from pathlib import Path

from scipy.stats import wilcoxon

HERE = Path(__file__).resolve().parent
TABLES = HERE.parent
KEY = ("predictor", "size", "layout", "seed")


def load(path: Path, lookahead: str | None = None) -> dict[tuple[str, ...], dict[str, str]]:
    """Return the ok high-budget rows of `path` by KEY (only `lookahead`'s, when given)."""
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["status"] == "ok" and r["budget"] == "high"]
    if lookahead is not None:
        rows = [r for r in rows if r["planner.lookahead_observed"] == lookahead]
    return {tuple(r[k] for k in KEY): r for r in rows}


def main() -> None:
    check = TABLES / "session20" / "lookahead_observed_check.csv"
    sets = {
        "0-3": (
            load(TABLES / "session15" / "efficiency_sparse.csv"),
            load(TABLES / "session20" / "efficiency_sparse.csv"),
            load(HERE / "efficiency_sparse.csv"),
        ),
        "4-7": (load(check, "0.5"), load(check, "1"), load(HERE / "stall_check.csv")),
    }
    sets["all"] = tuple({**a, **b} for a, b in zip(sets["0-3"], sets["4-7"], strict=True))
    print("| method | size | seeds | n | defaults | lookahead alone | both | both − defaults (p) "
          "| rolled over (d / l / b) | gave up (d / l / b) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for m in ("oracle", "npe"):
        for s in ("15x15", "30x30"):
            for name, (d, la, both) in sets.items():
                ks = sorted(k for k in both if k[:2] == (m, s) and k in d and k in la)
                eff = [[float(t[k]["efficiency"]) for k in ks] for t in (d, la, both)]
                diff = [b - a for a, b in zip(eff[0], eff[2], strict=True)]
                p = wilcoxon(diff).pvalue if any(diff) else 1.0
                tip, gave = (
                    " / ".join(str(sum(int(t[k][col]) for k in ks)) for t in (d, la, both))
                    for col in ("robots_tipped", "robots_gave_up")
                )
                means = [sum(e) / len(e) for e in eff]
                print(f"| {m} | {s} | {name} | {len(ks)} | {means[0]:.2f} | {means[1]:.2f} | "
                      f"{means[2]:.2f} | {means[2] - means[0]:+.2f} ({p:.2g}) | {tip} | {gave} |")


if __name__ == "__main__":
    main()
