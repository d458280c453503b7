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
from scipy import stats

NOT_LEARNED = {"inpaint", "inpaint-ns", "npe", "db", "oracle"}


def main(folder: str, base: str = "inpaint") -> None:
    vals: dict = defaultdict(dict)  # (method, condition, metric) -> {sample: value}
    with open(f"{folder}/samples.csv") as f:
        for r in csv.DictReader(f):
            for metric in ("mse_unobserved", "oiou_unobserved"):
                vals[(r["method"], r["condition"], metric)][r["sample"]] = float(r[metric])
    methods = sorted({m for m, _, _ in vals if m not in NOT_LEARNED})
    for cond in sorted({c for _, c, _ in vals}):
        print(f"## {cond}")
        for m in methods:
            cells, ok = [], True
            for metric, better in (("mse_unobserved", np.less), ("oiou_unobserved", np.greater)):
                a, b = vals[(m, cond, metric)], vals[(base, cond, metric)]
                keys = sorted(set(a) & set(b))
                x = np.array([a[k] for k in keys])
                y = np.array([b[k] for k in keys])
                good = np.isfinite(x) & np.isfinite(y)
                x, y = x[good], y[good]
                p = min(1.0, len(methods) * stats.wilcoxon(x, y).pvalue)
                tie_ok = metric.startswith("oiou") and x.mean() == y.mean()  # "at least"
                ok &= bool(better(x.mean(), y.mean())) or tie_ok
                name = metric.split("_")[0]
                cells.append(f"{name} {x.mean():.4g} vs {y.mean():.4g} (p = {p:.2g})")
            print(f"{m:12s} " + "; ".join(cells) + ("  met" if ok else "  NOT met"))


if __name__ == "__main__":
    main(*sys.argv[1:3])
