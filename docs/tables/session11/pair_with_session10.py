"""Pair a study's results.csv with session 10's Table II rows (same trials, same planner).

    python docs/tables/session11/pair_with_session10.py RESULTS_CSV [METHOD]

Prints the mean team coverage per size and budget for npe, aem, 4cnet, METHOD (default
4cnet-ft) and oracle, and paired Wilcoxon signed-rank p-values (uncorrected) of METHOD
against each of npe, aem, taem, 4cnet-nocn and 4cnet.
"""

import csv
import sys

import numpy as np
from scipy.stats import wilcoxon

OLD = "docs/tables/session10/table2_results.csv"


def main() -> None:
    rows = list(csv.DictReader(open(OLD))) + list(csv.DictReader(open(sys.argv[1])))
    tab: dict[str, dict[tuple, float]] = {}
    for r in rows:
        if r["status"] == "ok":
            key = (r["size"], r["budget"], r["layout"], r["seed"])
            tab.setdefault(r["predictor"], {})[key] = float(r["team_coverage"])
    ft = sys.argv[2] if len(sys.argv) > 2 else "4cnet-ft"
    for size in ("15x15", "30x30"):
        for b in ("low", "medium", "high"):
            ks = [k for k in tab.get(ft, {}) if k[0] == size and k[1] == b]
            if ks:
                means = [
                    f"{m} {np.mean([tab[m][k] for k in ks if k in tab[m]]):.1f}"
                    for m in ("npe", "aem", "4cnet", ft, "oracle")
                ]
                print(f"{size} {b}: " + "  ".join(means))
        ks = [k for k in tab.get(ft, {}) if k[0] == size]
        for m in ("npe", "aem", "taem", "4cnet-nocn", "4cnet") if ks else ():
            ok = [k for k in ks if k in tab[m]]
            a = np.array([tab[ft][k] for k in ok])
            b = np.array([tab[m][k] for k in ok])
            p = wilcoxon(a, b).pvalue if np.any(a != b) else 1.0
            print(f"  {size} {ft} vs {m}: mean diff {np.mean(a - b):+.2f} (n={len(ok)}), p={p:.3g}")


if __name__ == "__main__":
    main()
