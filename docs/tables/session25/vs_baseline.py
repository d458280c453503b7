"""Issue 10, item 3's target on a held-out family: every learned method against one baseline.

Reads the ``samples.csv`` of a `fourcnet eval` folder and prints, per condition, each method's
mean MSE and OIOU over the unobserved region beside the baseline's, with the paired Wilcoxon
p (Bonferroni over the methods compared) and whether the target holds (OIOU at least the
baseline's, MSE below it).

    python docs/tables/session25/vs_baseline.py runs/out/eval/rocky_dmt [inpaint]
"""

from __future__ import annotations

import csv
import sys
from collections import defaultdict

import numpy as np

from testbed.core.stats import wilcoxon_vs

NOT_LEARNED = {"inpaint", "inpaint-ns", "npe", "db", "oracle"}
METRICS = (("mse_unobserved", np.less), ("oiou_unobserved", np.greater))


def main(folder: str, base: str = "inpaint") -> None:
    vals: dict = defaultdict(dict)  # (method, condition, metric) -> {sample: value}
    with open(f"{folder}/samples.csv") as f:
        for r in csv.DictReader(f):
            for metric, _ in METRICS:
                vals[(r["method"], r["condition"], metric)][r["sample"]] = float(r[metric])
    methods = sorted({m for m, _, _ in vals if m not in NOT_LEARNED})
    names = [base, *methods]
    for cond in sorted({c for _, c, _ in vals}):
        print(f"## {cond}")
        rows: dict[str, list[str]] = {m: [] for m in methods}
        ok = dict.fromkeys(methods, True)
        for metric, better in METRICS:
            keys = sorted(vals[(base, cond, metric)])
            cols = np.array([[vals[(m, cond, metric)].get(k, np.nan) for k in keys] for m in names])
            tests = wilcoxon_vs(cols, names, base)  # Bonferroni over the methods compared
            y = cols[0]
            for i, m in enumerate(methods, start=1):
                good = np.isfinite(cols[i]) & np.isfinite(y)
                xm, ym = cols[i][good].mean(), y[good].mean()
                tie_ok = metric.startswith("oiou") and xm == ym  # "at least"
                ok[m] &= bool(better(xm, ym)) or tie_ok
                p = f"{tests[m][0]:.2g}" if m in tests else "—"
                rows[m].append(f"{metric.split('_')[0]} {xm:.4g} vs {ym:.4g} (p = {p})")
        for m in methods:
            print(f"{m:12s} " + "; ".join(rows[m]) + ("  met" if ok[m] else "  NOT met"))


if __name__ == "__main__":
    main(*sys.argv[1:3])
