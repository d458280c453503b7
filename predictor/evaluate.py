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


# -- figure.png (the paper's Fig. 7 layout) --------------------------------------------------

UNOBSERVED_COLOR = "#d9c27e"
"""Colour of unobserved cells in map figures (the input column here, observed maps in the
study's map_sequence.png)."""
TRAJECTORY_COLOR = "#7cfc00"
"""Colour of received trajectory cells drawn over a map."""


def map_colormap():
    """Return the map-image colormap: terrain in greys (0 to 0.6 = z_max), obstacles purple.

    Values above ``TERRAIN_SCALE`` are no terrain height, so they leave the grey ramp: a light
    patch of ground cannot be mistaken for a predicted obstacle. NaN draws as unobserved.
    """
    from matplotlib.colors import LinearSegmentedColormap

    from testbed.core.maps import TERRAIN_SCALE

    return LinearSegmentedColormap.from_list("fourcnet-map", [
        (0.0, (0.08, 0.08, 0.08)),
        (TERRAIN_SCALE, (0.9, 0.9, 0.9)),
        (TERRAIN_SCALE + 0.01, (0.85, 0.65, 0.95)),
        (1.0, (0.3, 0.0, 0.45)),
    ]).with_extremes(bad=UNOBSERVED_COLOR)


def map_key(fig, cmap, axes: list, z_max: float | None = None):
    """Draw the map colormap's colorbar beside ``axes``: ground heights, threshold, obstacle."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    from testbed.core.maps import OBSTACLE_THRESHOLD, TERRAIN_SCALE

    bar = fig.colorbar(ScalarMappable(Normalize(0.0, 1.0), cmap), ax=axes, shrink=0.9,
                       ticks=[0.0, TERRAIN_SCALE / 2, TERRAIN_SCALE, OBSTACLE_THRESHOLD, 1.0])
    mid, top = ((f"{z_max / 2:g} m", f"{z_max:g} m") if z_max is not None
                else ("ground z_max / 2", "ground z_max"))
    bar.ax.set_yticklabels(["ground 0 m", mid, top, f"{OBSTACLE_THRESHOLD:g}: obstacle above",
                            "obstacle"], fontsize=7)
    bar.set_label(f"map value (terrain {TERRAIN_SCALE:g} z / z_max)", fontsize=7)
    return bar


def confidence_key(fig, axes: list):
    """Draw the confidence colorbar (cividis, 0 = unsure, 1 = certain) beside ``axes``."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    bar = fig.colorbar(ScalarMappable(Normalize(0.0, 1.0), "cividis"), ax=axes, shrink=0.9,
                       ticks=[0.0, 0.5, 1.0])
    bar.ax.set_yticklabels(["0 unsure", "0.5", "1 certain"], fontsize=7)
    bar.set_label("confidence", fontsize=7)
    return bar


@dataclass(frozen=True)
class FigureRow:
    """One row of figure.png: one sample under one condition, and every method's answer.

    Images are ``[H, W]`` with row 0 = south (drawn north-up). scores: per method, its MSE
    (x255 scale) and OIOU over the sample's unobserved cells; confidence: per method that has
    one.
    """

    sample: int
    condition: str
    observed: np.ndarray
    mask: np.ndarray
    trajectories: np.ndarray
    truth: np.ndarray
    predictions: dict[str, np.ndarray]
    confidence: dict[str, np.ndarray]
    scores: dict[str, dict[str, float]]

    @property
    def observed_share(self) -> float:
        """Return the share of observed cells, in [0, 1]."""
        return float(np.asarray(self.mask, bool).mean())

    @property
    def label(self) -> str:
        """Return the row's label: sample id, condition and observed share."""
        return (f"sample {self.sample}\n{self.condition}\n"
                f"{100 * self.observed_share:.0f}% observed")


def figure_rows(
    methods: dict[str, Predictor],
    batch_fn,
    conds: list[tuple[str, np.ndarray, int]],
    sample_ids: np.ndarray,
    k: int,
) -> list[FigureRow]:
    """Return ``k`` figure rows spread over the conditions (in order), samples evenly spaced.

    ``batch_fn`` and ``conds`` are `run_eval`'s and `conditions`' (``sample_ids`` maps a
    position in the split to its dataset id). Each condition gets ``k // len(conds)`` rows,
    the first ones one more, while samples last.
    """
    share = [k // len(conds) + (i < k % len(conds)) for i in range(len(conds))]
    rows = []
    for (label, pool, c), count in zip(conds, share, strict=True):
        if count == 0:
            continue
        idx = pool[np.linspace(0, len(pool) - 1, min(count, len(pool))).astype(int)]
        truth, obs, mask, traj = batch_fn(idx, c)
        preds = {name: m.predict(obs, mask, traj) for name, m in methods.items()}
        for j, i in enumerate(idx):
            scores = {}
            for name, p in preds.items():
                v = metrics.evaluate(p.image[j][None], truth[j], mask[j], None, p.threshold,
                                     fsim_metric=False)
                scores[name] = {"mse": float(v["mse_unobserved"][0]),
                                "oiou": float(v["oiou_unobserved"][0])}
            rows.append(FigureRow(
                int(sample_ids[i]), label, obs[j], mask[j], traj[j], truth[j],
                {name: p.image[j] for name, p in preds.items()},
                {name: p.confidence[j] for name, p in preds.items() if p.confidence is not None},
                scores,
            ))
    return rows


def figure_columns(rows: list[FigureRow], methods: list[str]) -> list[tuple[str, str]]:
    """Return figure.png's columns as ``(kind, method)``: input, each method's prediction
    (and its confidence where it has one), ground truth."""
    cols = [("input", "")]
    for m in methods:
        cols.append(("prediction", m))
        if any(m in r.confidence for r in rows):
            cols.append(("confidence", m))
    return [*cols, ("truth", "")]


def figure_grid(rows: list[FigureRow], methods: list[str], path: Path) -> None:
    """Write figure.png: one row per `FigureRow`, the columns of `figure_columns`.

    The input column is the observed map (unobserved cells in `UNOBSERVED_COLOR`) with the
    received trajectories; under each prediction its MSE and OIOU on the unobserved cells.
    """
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import to_rgba
    from matplotlib.figure import Figure

    from testbed.core.runio import write_bytes_atomic

    cols = figure_columns(rows, methods)
    fig = Figure(figsize=(1.9 * len(cols) + 1.6, 2.1 * len(rows) + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(rows), len(cols), squeeze=False)
    cmap = map_colormap()
    for i, r in enumerate(rows):
        for j, (kind, m) in enumerate(cols):
            ax = axes[i][j]
            ax.set_xticks([])
            ax.set_yticks([])
            if kind == "input":
                img = np.where(r.mask, r.observed, np.nan)
            elif kind == "prediction":
                img = r.predictions[m]
            elif kind == "confidence":
                img = r.confidence.get(m)
            else:
                img = r.truth
            if img is None:
                ax.set_axis_off()
                continue
            conf = kind == "confidence"
            ax.imshow(np.flipud(np.ma.masked_invalid(np.asarray(img, float))),
                      cmap="cividis" if conf else cmap, vmin=0.0, vmax=1.0,
                      interpolation="nearest")
            if kind == "input" and np.any(r.trajectories > 0.5):
                overlay = np.zeros((*r.trajectories.shape, 4))
                overlay[r.trajectories > 0.5] = to_rgba(TRAJECTORY_COLOR)
                ax.imshow(np.flipud(overlay), interpolation="nearest")
            if kind == "prediction":
                s = r.scores[m]
                ax.set_xlabel(f"MSE {s['mse']:.0f} · OIOU {s['oiou']:.2f}", fontsize=7)
            if i == 0:
                ax.set_title(m if kind == "prediction" else f"{m} confidence" if conf
                             else "input" if kind == "input" else "ground truth", fontsize=8)
            if j == 0:
                ax.set_ylabel(r.label, fontsize=7)
    map_axes = [axes[i][j] for i in range(len(rows)) for j, (kind, _) in enumerate(cols)
                if kind != "confidence"]
    map_key(fig, cmap, map_axes)
    conf_axes = [axes[i][j] for i in range(len(rows)) for j, (kind, _) in enumerate(cols)
                 if kind == "confidence"]
    if conf_axes:
        confidence_key(fig, conf_axes)
    fig.suptitle("Input (trajectories in green), predictions with MSE (x255) and OIOU over "
                 "the unobserved cells, confidence, ground truth", fontsize=8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    try:
        write_bytes_atomic(path, buf.getvalue())
    except OSError as exc:
        raise OSError(f"could not write figure {path}: {exc}") from exc
