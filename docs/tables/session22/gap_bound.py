"""How far every measured world is from a 10-point oracle - npe gap (session 22, issue 9).

    python docs/tables/session22/gap_bound.py [CSV ...]

Reads study rows (results.csv files, default: every gap / Table II file under docs/tables
that has both `oracle` and `npe` trials), pairs oracle and npe trials that share every other
grid column, and prints per variant (world, size, budget and any extra grid column):

- n: paired trials; oracle and npe efficiency (team coverage / sweep limit, %);
- gap: mean oracle - npe team coverage (points);
- eff_diff_for_10: the efficiency difference (points) that a 10-point gap needs at that
  sweep limit (1000 / limit), against the measured one (eff_diff = oracle eff - npe eff).

Writes the rows to docs/tables/session22/gap_bound.csv.
"""

from __future__ import annotations

import csv
import statistics as st
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
SKIP = {"predictor", "status", "team_coverage", "sweep_limit", "efficiency", "sim_time",
        "wall_s", "trial", "error", "robots_tipped", "robots_gave_up"}
PAIR = ("layout", "seed")


def rows_of(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return [r for r in csv.DictReader(f) if r.get("status", "ok") in ("ok", "done")]


def main(paths: list[Path]) -> list[dict[str, object]]:
    out = []
    for path in paths:
        rows = rows_of(path)
        if not {"oracle", "npe"} <= {r["predictor"] for r in rows}:
            continue
        keys = [k for k in rows[0] if k not in SKIP]
        variant_keys = [k for k in keys if k not in PAIR]
        trials = {(r["predictor"], *(r[k] for k in keys)): r for r in rows}
        cells = defaultdict(list)
        for r in rows:
            if r["predictor"] != "oracle":
                continue
            npe = trials.get(("npe", *(r[k] for k in keys)))
            if npe is None:
                continue
            cells[tuple(r[k] for k in variant_keys)].append((r, npe))
        for variant, pairs in sorted(cells.items()):
            lim = st.mean(float(o["sweep_limit"]) for o, _ in pairs)
            eo = st.mean(float(o["efficiency"]) for o, _ in pairs)  # coverage / limit, %
            en = st.mean(float(n["efficiency"]) for _, n in pairs)
            gap = st.mean(float(o["team_coverage"]) - float(n["team_coverage"]) for o, n in pairs)
            out.append({
                "file": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path),
                "variant": " ".join(f"{k}={v}" for k, v in zip(variant_keys, variant, strict=True)),
                "n": len(pairs), "sweep_limit": round(lim, 1), "oracle_eff": round(eo, 1),
                "npe_eff": round(en, 1), "eff_diff": round(eo - en, 1), "gap": round(gap, 2),
                "eff_diff_for_10": round(1000 / lim, 1),
            })
    return out


if __name__ == "__main__":
    args = [Path(a) for a in sys.argv[1:]] or sorted(
        p for p in (ROOT / "docs" / "tables").rglob("*.csv")
        if p.name.startswith(("gap_", "table2_results", "deep_rings", "efficiency"))
        and p.name != "gap_bound.csv"
    )
    res, seen = [], set()
    for r in main(args):  # Table II files repeat earlier sessions' rows: keep the first
        key = tuple(v for k, v in r.items() if k != "file")
        if key not in seen:
            seen.add(key)
            res.append(r)
    cols = list(res[0]) if res else []
    with open(Path(__file__).with_name("gap_bound.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, cols)
        w.writeheader()
        w.writerows(res)
    print("| file | variant | n | limit | oracle eff | npe eff | diff | gap | diff for 10 |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in res:
        print("| " + " | ".join(str(r[c]) for c in cols) + " |")
