"""The Table I harness: every registered method on the same test samples, with statistics.

Conditions follow the paper's Table I: single-robot samples (no trajectories) and 2-6 robot
samples at each CSP. For each (method, condition) the harness writes one CSV row per sample,
a markdown table of means +- std, a Friedman test across methods per condition and metric,
post-hoc Wilcoxon signed-rank tests of a reference method against each other method with a
Bonferroni correction, and a figure grid like the paper's Fig. 7.
"""

from __future__ import annotations

import csv
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from predictor import metrics
from predictor.base import Predictor
from testbed.core import stats as paired

METRICS = ("mse", "oiou", "fsim", "vts", "auroc")
"""The table's columns; ``auroc`` (`metrics.uncertainty_auroc`, unobserved region only) is
nan for methods without a confidence."""
LOWER_IS_BETTER = {"mse"}


@dataclass
class EvalResult:
    """Per-sample metric values: ``values[(method, condition)][metric_key] -> [n]``."""

    values: dict[tuple[str, str], dict[str, np.ndarray]] = field(default_factory=dict)
    seconds_per_sample: dict[str, float] = field(default_factory=dict)
    thresholds: dict[str, float] = field(default_factory=dict)


def conditions(n_robots: np.ndarray, csps: tuple[float, ...]) -> list[tuple[str, np.ndarray, int]]:
    """Return ``(label, sample indices, csp index or -1)`` for the Table I conditions."""
    single = np.flatnonzero(n_robots == 0)
    multi = np.flatnonzero(n_robots > 0)
    out = [("1 robot", single, -1)] if len(single) else []
    out += [(f"2-6 robots, CSP {int(round(100 * q))}%", multi, k) for k, q in enumerate(csps)]
    return [c for c in out if len(c[1])]


def run_eval(
    methods: dict[str, Predictor],
    batch_fn,
    n_robots: np.ndarray,
    csps: tuple[float, ...],
    batch_size: int = 32,
    progress: bool = False,
    near_radius_cells: float | None = None,
) -> EvalResult:
    """Return per-sample metrics of every method on every condition.

    ``batch_fn(indices, csp_index)`` returns ``(truth, observed_image, mask, trajectories)``
    float32/bool ``[B, H, W]`` arrays (trajectories all zero for csp_index -1).
    """
    res = EvalResult()
    conds = conditions(n_robots, csps)
    total = sum(len(ix) for _, ix, _ in conds) * len(methods)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="sample", desc="eval", leave=False)
    for name, method in methods.items():
        spent, count = 0.0, 0
        for label, idx, k in conds:
            acc: dict[str, list[np.ndarray]] = {}
            for lo in range(0, len(idx), batch_size):
                sel = idx[lo : lo + batch_size]
                truth, obs, mask, traj = batch_fn(sel, k)
                t0 = time.perf_counter()
                pred = method.predict(obs, mask, traj)
                spent += time.perf_counter() - t0
                count += len(sel)
                res.thresholds[name] = float(pred.threshold)
                # VTS is judged on the trajectories the robots really drove (CSP 100 %), so a
                # method is not rewarded for the points the radio dropped.
                full = batch_fn(sel, len(csps) - 1)[3] if k >= 0 else traj
                vals = metrics.evaluate(
                    pred.image, truth, mask, full, pred.threshold,
                    near_radius_cells=near_radius_cells,
                )
                vals["auroc_unobserved"] = (
                    np.full(len(sel), np.nan)
                    if pred.confidence is None
                    else metrics.uncertainty_auroc(
                        pred.image, truth, pred.confidence, ~np.asarray(mask, bool),
                        pred.threshold,
                    )
                )
                for key, v in vals.items():
                    acc.setdefault(key, []).append(np.asarray(v, dtype=np.float64))
                if bar is not None:
                    bar.update(len(sel))
            res.values[(name, label)] = {k2: np.concatenate(v) for k2, v in acc.items()}
        res.seconds_per_sample[name] = spent / max(count, 1)
    if bar is not None:
        bar.close()
    return res


def write_csv(
    res: EvalResult, sample_ids: np.ndarray, conds_index: dict[str, np.ndarray], path: Path
) -> None:
    """Write one row per (method, condition, sample) with every metric."""
    path.parent.mkdir(parents=True, exist_ok=True)
    keys = sorted({k for v in res.values.values() for k in v})
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "condition", "sample", *keys])
        for (method, cond), vals in res.values.items():
            for j, s in enumerate(sample_ids[conds_index[cond]]):
                w.writerow([method, cond, int(s), *(f"{vals[k][j]:.6g}" for k in keys)])
    tmp.replace(path)


def significance(res: EvalResult, reference: str | None) -> dict[str, Any]:
    """Return Friedman p-values per (condition, metric) and Bonferroni-corrected Wilcoxon tests.

    Samples with an undefined metric (NaN, e.g. VTS without trajectory cells) are dropped
    pairwise. The Wilcoxon tests compare ``reference`` against each other method; their
    p-values are multiplied by the number of comparisons (Bonferroni), capped at 1.
    """
    methods = sorted({m for m, _ in res.values})
    conds = sorted({c for _, c in res.values}, key=_cond_order)
    out: dict[str, Any] = {"friedman": {}, "wilcoxon": {}, "reference": reference}
    for cond in conds:
        for metric_key in sorted(res.values[(methods[0], cond)]):
            cols = np.stack([res.values[(m, cond)][metric_key] for m in methods])
            fr = paired.friedman(cols)
            if fr is not None:
                out["friedman"][f"{cond} | {metric_key}"] = fr[0]
            if reference is None:
                continue
            for m, (p, _) in paired.wilcoxon_vs(cols, methods, reference).items():
                out["wilcoxon"][f"{cond} | {metric_key} | {reference} vs {m}"] = p
    return out


def _cond_order(c: str) -> tuple[int, str]:
    return (0 if c.startswith("1 ") else 1, c)


def markdown_table(res: EvalResult, sig: dict[str, Any], region: str = "unobserved") -> str:
    """Return a markdown table of mean +- std per condition and method, one column per metric."""
    methods = sorted({m for m, _ in res.values})
    conds = sorted({c for _, c in res.values}, key=_cond_order)
    shown = METRICS if region == "unobserved" else METRICS[:-1]  # AUROC: unobserved only
    cols = [f"{m}_{region}" for m in shown]
    auroc_note = (
        "; AUROC: how well the method's uncertainty ranks its wrong cells first, 0.5 = "
        "chance, — without a confidence"
        if "auroc" in shown
        else ""
    )
    lines = [
        f"Metrics over the {region} region (MSE on the x255 scale: lower is better; "
        f"OIOU, FSIM, VTS: higher is better{auroc_note}).",
        "",
        "| condition | method | threshold | s/sample | "
        + " | ".join(m.upper() for m in shown)
        + " |",
        "|---|---|---|---|" + "---|" * len(shown),
    ]
    for cond in conds:
        for m in methods:
            vals = res.values[(m, cond)]
            cells = []
            for c in cols:
                v = vals.get(c, np.array([np.nan]))
                total = len(v)
                v = v[np.isfinite(v)]
                # Undefined everywhere (e.g. VTS without trajectories) is shown as a dash;
                # defined on only some samples, the cell says on how many.
                cell = f"{v.mean():.4g} ± {v.std():.3g}" if len(v) else "—"
                if 0 < len(v) < total:
                    cell += f" (n = {len(v)} of {total})"
                cells.append(cell)
            lines.append(
                f"| {cond} | {m} | {res.thresholds.get(m, float('nan')):.2f} | "
                f"{res.seconds_per_sample.get(m, float('nan')):.4f} | " + " | ".join(cells) + " |"
            )
    if sig.get("reference"):
        lines += [
            "",
            f"Wilcoxon signed-rank, {sig['reference']} vs each method, Bonferroni-"
            f"corrected p ({region} region):",
            "",
        ]
        for key, p in sig["wilcoxon"].items():
            if f"_{region}" in key:
                lines.append(f"- {key}: p = {p:.3g}")
    return "\n".join(lines) + "\n"


def figure_grid(
    samples: list[dict[str, np.ndarray]], methods: list[str], path: Path, scale: int = 3
) -> None:
    """Write a PNG grid like Fig. 7: input (trajectories in red), each method, ground truth.

    Each sample dict holds ``observed``, ``mask``, ``trajectories``, ``truth`` and one entry
    per method name with its predicted image (all ``[H, W]``, row 0 = south; drawn north-up).
    """
    rows = []
    for s in samples:

        def gray(img: np.ndarray) -> np.ndarray:
            g = np.clip(np.flipud(img) * 255, 0, 255).astype(np.uint8)
            return cv2.cvtColor(g, cv2.COLOR_GRAY2BGR)

        inp = gray(np.where(s["mask"], s["observed"], 0.0))
        red = np.flipud(s["trajectories"] > 0.5)
        inp[red] = (0, 0, 255)
        tiles = [inp] + [gray(s[m]) for m in methods] + [gray(s["truth"])]
        pad = [
            cv2.copyMakeBorder(t, 2, 2, 2, 2, cv2.BORDER_CONSTANT, value=(255, 255, 255))
            for t in tiles
        ]
        rows.append(np.hstack(pad))
    grid = np.vstack(rows)
    grid = cv2.resize(grid, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    header = np.full((24, grid.shape[1], 3), 255, np.uint8)
    labels = ["input", *methods, "ground truth"]
    width = grid.shape[1] / len(labels)
    for i, lab in enumerate(labels):
        cv2.putText(
            header,
            lab,
            (int(i * width) + 4, 17),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.vstack([header, grid])):
        raise OSError(f"could not write figure {path}")
