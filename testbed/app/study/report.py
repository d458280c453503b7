"""A study's report: results.csv, table.md (Table II with its tests) and PNG figures.

Everything is computed from the rows of `testbed.app.study.runner.run_study` and the trial
folders, and every file is written with `testbed.core.runio.write_bytes_atomic`, so an
interrupted report leaves the previous version or the new one, never half of one.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from testbed.app.study.spec import COLUMNS, RESULTS, StudyRun
from testbed.core import stats
from testbed.core.runio import write_bytes_atomic

TABLE_KEYS = ("world", "size", "budget")
"""Axes that always index a row of table.md; any other multi-valued grid axis is added."""
REPLICATES = ("layout", "seed")
"""Axes averaged over within a cell of table.md (and paired across methods in the tests)."""
SEQUENCE_FRAMES = 4
"""Time points in the map / prediction / confidence figure."""


def result_columns(run: StudyRun) -> list[str]:
    """Return results.csv's columns: the fixed axes, the other grid axes, the results."""
    extra = [a for a, _ in run.study.axes if a not in COLUMNS]
    return [
        *COLUMNS, *extra, "status", *RESULTS, "robots_tipped", "robots_gave_up", "exchanges",
        "sim_time", "wall_s", "trial", "error",
    ]


def results_csv(run: StudyRun) -> str:
    """Return results.csv's text: one row per trial that has run (failed ones included)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = result_columns(run)
    w.writerow(cols)
    for row in run.rows:
        cells = []
        for c in cols:
            v = row.get(c)
            cells.append("" if v is None else f"{v:.6g}" if isinstance(v, float) else v)
        w.writerow(cells)
    return buf.getvalue()


# -- table.md --------------------------------------------------------------------------------


def _methods(run: StudyRun) -> list[str]:
    return list(dict.fromkeys(r["predictor"] for r in run.rows))


def _row_keys(run: StudyRun) -> list[str]:
    extra = [a for a, v in run.study.axes if a not in COLUMNS and len(v) > 1]
    return [*TABLE_KEYS, *extra]


def _block_keys(run: StudyRun) -> list[str]:
    """Return the axes of a paired block: every axis column but the method."""
    return [c for c in result_columns(run)[: result_columns(run).index("status")]
            if c != "predictor"]


def _fmt(values: list[float], failed: int, digits: int = 1) -> str:
    n = len(values)
    if n == 0:
        text = "—"
    elif n == 1:
        text = f"{values[0]:.{digits}f}"
    else:
        text = f"{np.mean(values):.{digits}f} ± {np.std(values, ddof=1):.{digits}f}"
    tail = f"n={n}" + (f", {failed} failed" if failed else "")
    return f"{text} ({tail})"


def _wide_table(run: StudyRun, metric: str, bold: bool = True) -> list[str]:
    """Return markdown lines: one row per table cell, one column per method (best in bold)."""
    keys, methods = _row_keys(run), _methods(run)
    groups: dict[tuple, dict[str, list]] = {}
    for r in run.rows:
        g = groups.setdefault(tuple(r[k] for k in keys), {m: [[], 0] for m in methods})
        if r["status"] == "ok" and r.get(metric) is not None:
            g[r["predictor"]][0].append(float(r[metric]))
        elif r["status"] != "ok":
            g[r["predictor"]][1] += 1
    lines = [
        "| " + " | ".join(keys) + " | " + " | ".join(methods) + " |",
        "|" + "---|" * (len(keys) + len(methods)),
    ]
    for key, g in groups.items():
        means = {m: np.mean(v) for m, (v, _) in g.items() if v}
        best = max(means.values()) if means else None
        cells = []
        for m in methods:
            text = _fmt(g[m][0], g[m][1])
            top = bold and m in means and len(means) > 1 and means[m] == best
            cells.append(f"**{text}**" if top else text)
        lines.append("| " + " | ".join(map(str, key)) + " | " + " | ".join(cells) + " |")
    return lines


def paired_columns(
    rows: Sequence[dict[str, Any]], methods: list[str], block_keys: list[str], metric: str
) -> np.ndarray:
    """Return ``[methods, blocks]`` values of ``metric``; NaN where a trial failed or is missing.

    A block is one combination of ``block_keys`` (all axes but the method), in first-seen order.
    """
    blocks: dict[tuple, int] = {}
    for r in rows:
        blocks.setdefault(tuple(r[k] for k in block_keys), len(blocks))
    cols = np.full((len(methods), len(blocks)), np.nan)
    for r in rows:
        v = r.get(metric)
        if r["status"] == "ok" and v is not None and r["predictor"] in methods:
            cols[methods.index(r["predictor"]), blocks[tuple(r[k] for k in block_keys)]] = v
    return cols


def _p(p: float | None) -> str:
    return "—" if p is None else f"{p:.3g}"


def _stats_lines(run: StudyRun, metric: str = "team_coverage") -> list[str]:
    """Return the Friedman and Bonferroni-Wilcoxon section: all blocks, then per table row."""
    methods, keys = _methods(run), _row_keys(run)
    blocks = _block_keys(run)
    ref = run.study.reference
    lines = [
        "## Statistics",
        "",
        f"Team coverage, paired across methods over blocks ({', '.join(blocks)}); a block "
        "with a failed or missing trial is left out. Friedman: any difference among the "
        f"methods. Wilcoxon signed-rank: {ref or 'no reference set'} against each method, "
        f"p multiplied by {max(len(methods) - 1, 1)} (Bonferroni), capped at 1. A test needs "
        f"{stats.MIN_BLOCKS} blocks (Friedman also 3 methods); '—' where it could not run.",
        "",
    ]
    if len(methods) < 2:
        return [*lines, "Only one method ran: no tests.", ""]
    others = [m for m in methods if m != ref] if ref in methods else []
    head = ["rows", "blocks", "Friedman p", *(f"{ref} vs {m}" for m in others)]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    groups: dict[str, list] = {"all": list(run.rows)}
    for r in run.rows:
        groups.setdefault(" ".join(str(r[k]) for k in keys), []).append(r)
    for name, rows in groups.items():
        cols = paired_columns(rows, methods, blocks, metric)
        fr = stats.friedman(cols)
        wil = stats.wilcoxon_vs(cols, methods, ref) if ref else {}
        n = int(np.isfinite(cols).all(axis=0).sum())
        cells = [name, str(n), _p(None if fr is None else fr[0])]
        cells += [_p(wil[m][0]) if m in wil else "—" for m in others]
        lines.append("| " + " | ".join(cells) + " |")
    return [*lines, ""]


def table_markdown(run: StudyRun, notes: Sequence[str] = ()) -> str:
    """Return table.md: coverage per method and cell, sweep limit / efficiency, tests, failures."""
    st = run.study
    ok = sum(r["status"] == "ok" for r in run.rows)
    failed = [r for r in run.rows if r["status"] != "ok"]
    lines = [f"# Study {st.name}", ""]
    if st.description:
        lines += [st.description, ""]
    lines += [
        f"Study file `{st.path}`: {len(run.specs)} trials in the grid; {ok} ok, "
        f"{len(failed)} failed, {len(run.specs) - len(run.rows)} not run yet.",
        "",
        "## Team coverage (% of the map)",
        "",
        f"Mean ± std over {', '.join(a for a in REPLICATES)} (n trials; failed trials are "
        "counted beside n and left out of the mean). Best mean per row in bold.",
        "",
        *_wide_table(run, "team_coverage"),
        "",
    ]
    titles = {
        "sweep_limit": "Sweep limit (% of the map the budgets could cover at best)",
        "efficiency": "Efficiency (team coverage, % of the sweep limit)",
    }
    for metric in RESULTS[1:]:
        if any(r.get(metric) is not None for r in run.rows):
            best = metric != "sweep_limit"  # the limit is the cell's, not the method's
            lines += [f"## {titles[metric]}", "", *_wide_table(run, metric, bold=best), ""]
    if any(r.get("exchanges") is not None for r in run.rows):
        lines += [
            "## Trajectory exchanges (per trial, summed over the robots)",
            "",
            "How often a robot received a teammate's trajectory (within `sim.comms.range`, "
            "kept at the CSP): with none, no CSP or trajectory-encoder effect can reach "
            "coverage.",
            "",
            *_wide_table(run, "exchanges", bold=False),
            "",
        ]
    lines += _stats_lines(run)
    tipped = [r for r in run.rows if r.get("robots_tipped")]
    if tipped:
        n = sum(int(r["robots_tipped"]) for r in tipped)
        lines += [
            "## Robots that tipped over",
            "",
            f"{n} robot(s) in {len(tipped)} trial(s) rolled over (tilt past "
            "`sim.tip_angle`) and stopped there; their trials count as they ended:",
            "",
            *_listed([f"- `{r['trial']}`: {r['robots_tipped']}" for r in tipped]),
            "",
        ]
    if failed:
        lines += ["## Failed trials", ""]
        lines += _listed([f"- `{r['trial']}`: {r['error'] or 'failed'}" for r in failed])
        lines.append("")
    if notes:
        lines += ["## Figures", "", *(f"- {n}" for n in notes), ""]
    return "\n".join(lines)


def _listed(items: list[str], cap: int = 50) -> list[str]:
    """Return the first ``cap`` list lines, and a line saying how many more results.csv has."""
    more = [f"- … and {len(items) - cap} more (results.csv lists them all)"]
    return items[:cap] + (more if len(items) > cap else [])


# -- figures ---------------------------------------------------------------------------------
#
# Each figure is drawn from plain numbers (`Panel` / `Series`) that a pure function computes
# from the rows and trial folders, so what a picture shows can be checked without reading
# pixels. A panel is one cell of the grid: every axis of table.md's rows (world, size, budget,
# and any other multi-valued axis such as robots or CSP) fixed, so no line or bar pools
# trials of unlike settings.

FRACTION_POINTS = 101
"""Points of coverage_energy.png's shared x axis (team energy used / team budget)."""
SPREAD = "± 1 std shaded"
"""What the band around each mean line of coverage_energy.png is."""


@dataclass(frozen=True)
class Series:
    """One method's values in one panel: mean, sample std (ddof 1) and trial count per x.

    std is NaN where n < 2 (no spread is drawn there); mean is NaN where n = 0.
    """

    method: str
    x: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    n: np.ndarray


@dataclass(frozen=True)
class Panel:
    """One panel of a figure: the grid cell it shows and one `Series` per method present."""

    title: str
    series: list[Series]
    ticks: list[str] = field(default_factory=list)
    """Category names at x = 0, 1, ... (bars); empty for a numeric x axis."""


def _cells(run: StudyRun, drop: Sequence[str] = ()) -> dict[tuple, list[dict[str, Any]]]:
    """Return the ok rows per cell: one combination of table.md's row axes but ``drop``."""
    keys = [k for k in _row_keys(run) if k not in drop]
    out: dict[tuple, list[dict[str, Any]]] = {}
    for r in run.rows:
        if r["status"] == "ok":
            out.setdefault(tuple((k, r[k]) for k in keys), []).append(r)
    return out


def _title(cell: tuple) -> str:
    """Return a panel title: ``hilly-garden 15x15 m, medium budget, robots 3``."""
    d = dict(cell)
    place = [str(d.pop("world"))] if "world" in d else []
    place += [f"{d.pop('size')} m"] if "size" in d else []
    parts = [" ".join(place)] if place else []
    if "budget" in d:
        parts.append(f"{d.pop('budget')} budget")
    parts += [f"{k.rsplit('.', 1)[-1]} {v}" for k, v in d.items()]
    return ", ".join(parts)


def _series(method: str, x: np.ndarray, groups: list[list[float]] | np.ndarray) -> Series:
    """Return the mean / std / n of each group of values (one group per x)."""
    n = np.array([len(g) for g in groups])
    mean = np.array([np.mean(g) if len(g) else np.nan for g in groups])
    std = np.array([np.std(g, ddof=1) if len(g) > 1 else np.nan for g in groups])
    return Series(method, np.asarray(x, dtype=float), mean, std, n)


def energy_curve(folder: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """Return a trial's (team energy used / team budget, team coverage %), or None.

    From metrics.jsonl, between the start (no energy used, the summary's initial coverage) and
    the summary's final values, so the curve ends at the trial's results.csv coverage. x is
    non-decreasing and may pass 1 by the last control step's overshoot of the budgets.
    """
    try:
        summary = json.loads((folder / "summary.json").read_text())
        text = (folder / "metrics.jsonl").read_text()
        budget = float(sum(r["energy_budget"] for r in summary["robots"]))
        end = (float(summary["team_energy_used"]), float(summary["team_coverage"]))
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not budget > 0:
        return None
    xs, ys = [], []
    if summary.get("initial_coverage") is not None:
        xs.append(0.0)
        ys.append(float(summary["initial_coverage"]))
    for line in text.splitlines():
        try:
            m = json.loads(line)
            xs.append(float(sum(m["energy_used"])))
            ys.append(float(m["team_coverage"]))
        except (ValueError, KeyError, TypeError):
            continue
    xs.append(end[0])
    ys.append(end[1])
    x = np.maximum.accumulate(np.asarray(xs)) / budget
    keep = np.r_[np.diff(x) > 0, True]  # one point per x: the last (largest coverage)
    return x[keep], np.asarray(ys)[keep]


def energy_panels(run: StudyRun) -> list[Panel]:
    """Return coverage_energy.png's numbers: per cell, coverage against budget share used.

    Each trial's curve is interpolated on one x grid from 0 to the cell's largest final
    share (at least 1) and holds its final coverage after it ends, so every trial counts at
    every x and each line ends at its method's mean team coverage in table.md.
    """
    panels = []
    for cell, rows in _cells(run).items():
        curves: dict[str, list] = {}
        for r in rows:
            c = energy_curve(run.folder / r["trial"])
            if c is not None:
                curves.setdefault(r["predictor"], []).append(c)
        if not curves:
            continue
        top = max(1.0, max(x[-1] for cs in curves.values() for x, _ in cs))
        grid = np.linspace(0.0, top, FRACTION_POINTS)
        series = []
        for m in _methods(run):
            if m in curves:
                ys = np.stack([np.interp(grid, x, y) for x, y in curves[m]])
                series.append(_series(m, grid, ys.T))
        panels.append(Panel(_title(cell), series))
    return panels


def bar_panels(run: StudyRun) -> list[Panel]:
    """Return budget_bars.png's numbers: per cell but budget, coverage per budget and method."""
    budgets = list(dict.fromkeys(r["budget"] for r in run.rows if r["status"] == "ok"))
    panels = []
    for cell, rows in _cells(run, drop=("budget",)).items():
        series = []
        for m in _methods(run):
            groups = [[float(r["team_coverage"]) for r in rows
                       if r["predictor"] == m and r["budget"] == b] for b in budgets]
            if any(groups):
                series.append(_series(m, np.arange(len(budgets)), groups))
        panels.append(Panel(_title(cell), series, ticks=budgets))
    return panels


def coverage_vs_panels(run: StudyRun, axis: str) -> list[Panel]:
    """Return coverage_vs_<axis>.png's numbers: per cell but ``axis``, coverage per value."""
    panels = []
    for cell, rows in _cells(run, drop=(axis,)).items():
        xs = sorted({float(r[axis]) for r in rows})
        series = []
        for m in _methods(run):
            groups = [[float(r["team_coverage"]) for r in rows
                       if r["predictor"] == m and float(r[axis]) == x] for x in xs]
            if any(groups):
                series.append(_series(m, np.asarray(xs), groups))
        panels.append(Panel(_title(cell), series))
    return panels


def _figure(ncols: int, nrows: int = 1, w: float = 4.2, h: float = 3.2, sharey: bool = False):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w * ncols, h * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharey=sharey)
    return fig, axes


def _panel_axes(count: int, most: int = 3):
    """Return (figure, one axes per panel) on a grid at most ``most`` panels wide."""
    ncols = min(count, most)
    nrows = -(-count // ncols)
    fig, axes = _figure(ncols, nrows, w=5.0, h=3.8, sharey=True)
    flat = list(axes.ravel())
    for ax in flat[count:]:
        ax.set_visible(False)
    return fig, flat[:count]


def _save(fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    write_bytes_atomic(path, buf.getvalue())


def _n_label(n: np.ndarray) -> str:
    """Return ``n=9``, or ``n=2-9`` where the trial count differs along the series."""
    present = n[n > 0]
    lo, hi = int(present.min()), int(present.max())
    return f"n={lo}" if lo == hi else f"n={lo}-{hi}"


def _colors(run: StudyRun) -> dict[str, str]:
    """Return one matplotlib colour per method, the same in every panel and figure."""
    return {m: f"C{i % 10}" for i, m in enumerate(_methods(run))}


def _whiskers(ax, x: np.ndarray, s: Series, color) -> None:
    """Draw ± 1 std error bars with caps at the points with n >= 2 only."""
    k = s.n >= 2
    if k.any():
        ax.errorbar(x[k], s.mean[k], yerr=s.std[k], fmt="none", ecolor=color, capsize=3,
                    elinewidth=1)


def coverage_energy_figure(run: StudyRun):
    """Return the coverage_energy.png figure, or None when no trial has a curve."""
    panels = energy_panels(run)
    if not panels:
        return None
    fig, axes = _panel_axes(len(panels))
    colors = _colors(run)
    for ax, p in zip(axes, panels, strict=True):
        for s in p.series:
            c = colors[s.method]
            ax.plot(s.x, s.mean, color=c, label=f"{s.method} ({_n_label(s.n)})")
            if (s.n >= 2).all():
                ax.fill_between(s.x, s.mean - s.std, s.mean + s.std, color=c, alpha=0.12,
                                linewidth=0)
        ax.axvline(1.0, color="0.5", linestyle=":", linewidth=1)
        ax.set_xlim(0.0, p.series[0].x[-1])
        ax.set_title(p.title, fontsize=9)
        ax.set_xlabel("team energy used / team budget")
        ax.set_ylabel("team coverage (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Mean over trials ({SPREAD});\na trial keeps its final coverage "
                 "after it ends", fontsize=9)
    return fig


def budget_bars_figure(run: StudyRun):
    """Return the budget_bars.png figure, or None when no trial is ok."""
    panels = bar_panels(run)
    if not panels:
        return None
    fig, axes = _panel_axes(len(panels))
    colors = _colors(run)
    for ax, p in zip(axes, panels, strict=True):
        width = 0.8 / max(len(p.series), 1)
        for j, s in enumerate(p.series):
            pos = s.x + (j - (len(p.series) - 1) / 2) * width
            k = s.n > 0
            ax.bar(pos[k], s.mean[k], width, color=colors[s.method], label=s.method)
            _whiskers(ax, pos, s, "black")
            for x, mean, std, n in zip(pos[k], s.mean[k], s.std[k], s.n[k], strict=True):
                top = mean + (std if n >= 2 else 0.0)
                ax.text(x, top, f"{n}", ha="center", va="bottom", fontsize=6)
        ax.set_xticks(np.arange(len(p.ticks)), p.ticks)
        ax.set_title(p.title, fontsize=9)
        ax.set_xlabel("energy budget")
        ax.set_ylabel("team coverage (%)")
        ax.grid(alpha=0.3, axis="y")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 3),
               fontsize=7, frameon=False)
    fig.suptitle("Mean over trials, ± 1 std where n ≥ 2;\nthe number on each bar is n",
                 fontsize=9)
    return fig


def coverage_vs_figure(run: StudyRun, axis: str):
    """Return the coverage_vs_<axis>.png figure, or None when no trial is ok."""
    panels = coverage_vs_panels(run, axis)
    if not panels:
        return None
    from matplotlib.ticker import MaxNLocator

    name = axis.rsplit(".", 1)[-1]
    fig, axes = _panel_axes(len(panels))
    colors = _colors(run)
    for ax, p in zip(axes, panels, strict=True):
        xs = p.series[0].x if p.series else np.array([])
        for s in p.series:
            c = colors[s.method]
            ax.plot(s.x, s.mean, marker="o", color=c, label=f"{s.method} ({_n_label(s.n)})")
            _whiskers(ax, s.x, s, c)
        if len(xs) and np.all(xs == np.round(xs)):
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        else:
            ax.set_xticks(xs, [f"{x:g}" for x in xs])
        ax.set_title(p.title, fontsize=9)
        ax.set_xlabel(name)
        ax.set_ylabel("team coverage (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"Team coverage against {name}: mean over trials, ± 1 std where n ≥ 2",
                 fontsize=9)
    return fig


def plot_coverage_energy(run: StudyRun, path: Path) -> bool:
    """Write coverage_energy.png (see `energy_panels`); False if no trial has a curve."""
    fig = coverage_energy_figure(run)
    if fig is not None:
        _save(fig, path)
    return fig is not None


def plot_budget_bars(run: StudyRun, path: Path) -> bool:
    """Write budget_bars.png (see `bar_panels`); False if no trial is ok."""
    fig = budget_bars_figure(run)
    if fig is not None:
        _save(fig, path)
    return fig is not None


def numeric_axes(run: StudyRun) -> list[str]:
    """Return the grid axes other than seed with several numeric values (robots, CSP, ...)."""
    out = []
    for axis, values in run.study.axes:
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        if axis != "seed" and len(values) > 1 and numeric:
            out.append(axis)
    return out


def plot_coverage_vs(run: StudyRun, axis: str, path: Path) -> bool:
    """Write coverage_vs_<axis>.png (see `coverage_vs_panels`); False if no trial is ok."""
    fig = coverage_vs_figure(run, axis)
    if fig is not None:
        _save(fig, path)
    return fig is not None


# -- map sequence (paper Figs. 12-13) --------------------------------------------------------

MAP_KINDS = ("observed", "predicted", "confidence")
"""The robot map images of a recording, below the ground truth in map_sequence.png."""


@dataclass(frozen=True)
class MapFrames:
    """What map_sequence.png shows of one robot at a few times.

    rows: ``ground truth`` and each recorded `MAP_KINDS` -> one float ``[H, W]`` image per
    time (north-up, map values in [0, 1]: terrain ``0.6 z / z_max``, obstacle 1, or the
    confidence), NaN where unobserved, None before the first image. positions: the robot's
    ``(x, y)`` in metres per time (None without a metrics row); path: its driven ``[N, 2]``
    up to each time. trajectories: bool ``[H, W]`` of received teammate trajectories per time.
    extent: ``(x0, x1, y0, y1)`` metres of the map. z_max: the terrain's height range, m.
    """

    robot: str
    times: np.ndarray
    rows: dict[str, list[np.ndarray | None]]
    positions: list[tuple[float, float] | None]
    paths: list[np.ndarray]
    trajectories: list[np.ndarray | None]
    extent: tuple[float, float, float, float]
    z_max: float


def _static_image(rrd: Path, entity: str) -> np.ndarray | None:
    """Return the uint8 image logged statically at ``entity`` of an .rrd, or None."""
    from rerun.chunk import RrdReader

    target = "/" + entity.strip("/")
    for chunk in RrdReader(rrd).stream():
        if chunk.entity_path != target or not chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if "Image:buffer" not in batch.schema.names:
            continue
        for buf, fmt in zip(batch.column("Image:buffer").to_pylist(),
                            batch.column("Image:format").to_pylist(), strict=True):
            if buf and fmt:
                h, w = int(fmt[0]["height"]), int(fmt[0]["width"])
                return np.asarray(buf[0], dtype=np.uint8).reshape(h, w)
    return None


def _poses(folder: Path, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (sim times, ``[N, 2]`` positions in m) of robot ``index`` from metrics.jsonl."""
    ts, xy = [], []
    try:
        text = (folder / "metrics.jsonl").read_text()
    except OSError:
        return np.zeros(0), np.zeros((0, 2))
    for line in text.splitlines():
        try:
            m = json.loads(line)
            ts.append(float(m["sim_time"]))
            xy.append([float(v) for v in m["poses"][index][:2]])
        except (ValueError, KeyError, TypeError, IndexError):
            continue
    return np.asarray(ts), np.asarray(xy, dtype=float).reshape(-1, 2)


def map_frames(folder: Path, robot: str = "robot0", frames: int = SEQUENCE_FRAMES) -> MapFrames:
    """Return one robot's `MapFrames` from a recorded trial folder.

    Maps come from recording.rrd (each time shows the image logged last at or before it),
    positions from metrics.jsonl, the map extent and height range from config.json.
    """
    from testbed.app.recording import OBSERVED_FLOOR
    from testbed.app.rrd import latest_at, read_image_series

    rrd = folder / "recording.rrd"
    series = {}
    for kind in MAP_KINDS:
        try:
            series[kind] = read_image_series(rrd, f"robots/{robot}/{kind}", "sim_time")
        except KeyError:
            continue
    if "observed" not in series:
        raise KeyError(f"{rrd}: no robots/{robot}/observed images")
    t_obs = series["observed"][0]
    times = np.linspace(t_obs[0], t_obs[-1], min(frames, len(t_obs)))

    def value(kind: str, img: np.ndarray | None) -> np.ndarray | None:
        if img is None:
            return None
        v = img.astype(np.float32)
        if kind == "observed":  # recording.observed_codes: 0 unobserved, else floor + span * v
            return np.where(img > 0, (v - OBSERVED_FLOOR) / (255 - OBSERVED_FLOOR), np.nan)
        return v / 255.0

    rows: dict[str, list[np.ndarray | None]] = {}
    truth = _static_image(rrd, "world/ground_truth")
    if truth is not None:
        rows["ground truth"] = [truth.astype(np.float32) / 255.0] * len(times)
    for kind, (ts, imgs) in series.items():
        rows[kind] = [value(kind, latest_at(ts, imgs, t)) for t in times]
    try:
        traj_ts, traj_imgs = read_image_series(rrd, f"robots/{robot}/trajectories", "sim_time")
        trajectories = [None if (im := latest_at(traj_ts, traj_imgs, t)) is None else im > 0
                        for t in times]
    except KeyError:
        trajectories = [None] * len(times)
    pose_t, pose_xy = _poses(folder, int(robot.removeprefix("robot") or 0))
    positions, paths = [], []
    for t in times:
        k = int(np.searchsorted(pose_t, t + 1e-9, side="right"))
        paths.append(pose_xy[:k])
        positions.append(tuple(pose_xy[k - 1]) if k else None)
    cfg = json.loads((folder / "config.json").read_text()).get("terrain", {})
    h, w = series["observed"][1][0].shape[:2]
    res = float(cfg.get("resolution", 0.1))
    return MapFrames(robot, times, rows, positions, paths, trajectories,
                     (0.0, w * res, 0.0, h * res), float(cfg.get("z_max", 0.3)))


def map_sequence_figure(frames: MapFrames, title: str = ""):
    """Return the map_sequence.png figure: one row per map kind, one column per time."""
    from matplotlib.colors import to_rgba
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from predictor.evaluate import (
        TRAJECTORY_COLOR,
        UNOBSERVED_COLOR,
        confidence_key,
        map_colormap,
        map_key,
    )
    from testbed.app.recording import robot_color

    kinds = list(frames.rows)
    fig, axes = _figure(len(frames.times), len(kinds), w=2.3, h=2.3)
    cmap = map_colormap()
    color = np.asarray(robot_color(int(frames.robot.removeprefix("robot") or 0))) / 255.0
    for i, kind in enumerate(kinds):
        for j, t in enumerate(frames.times):
            ax = axes[i][j]
            img = frames.rows[kind][j]
            if img is not None:
                ax.imshow(np.ma.masked_invalid(img), cmap="cividis" if kind == "confidence"
                          else cmap, vmin=0.0, vmax=1.0, extent=frames.extent,
                          interpolation="nearest")
            traj = frames.trajectories[j]
            if kind in ("observed", "predicted") and traj is not None and traj.any():
                overlay = np.zeros((*traj.shape, 4))
                overlay[traj] = to_rgba(TRAJECTORY_COLOR)
                ax.imshow(overlay, extent=frames.extent, interpolation="nearest")
            path = frames.paths[j]
            if len(path) > 1:
                ax.plot(path[:, 0], path[:, 1], color=color, linewidth=0.8)
            if frames.positions[j] is not None:
                ax.plot(*frames.positions[j], marker="o", markersize=6, color=color,
                        markeredgecolor="white", markeredgewidth=1.0)
            ax.set_xlim(frames.extent[:2])
            ax.set_ylim(frames.extent[2:])
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(f"t = {t:.0f} s", fontsize=9)
            if j == 0:
                ax.set_ylabel(kind)
    columns = range(len(frames.times))
    map_key(fig, cmap, [axes[i][j] for i, k in enumerate(kinds) if k != "confidence"
                        for j in columns], frames.z_max)
    if "confidence" in kinds:
        confidence_key(fig, [axes[kinds.index("confidence")][j] for j in columns])
    keys = [
        Patch(color=UNOBSERVED_COLOR, label="unobserved"),
        Patch(color=TRAJECTORY_COLOR, label="received trajectories"),
        Line2D([], [], color=color, marker="o", markeredgecolor="white",
               label=f"{frames.robot} (position, path)"),
    ]
    fig.legend(handles=keys, loc="outside lower center", ncol=3, fontsize=7, frameon=False)
    fig.suptitle(title or frames.robot, fontsize=9)
    return fig


def _recorded_trial(run: StudyRun) -> Path | None:
    """Return the folder of the trial shown in the map sequence (reference method first)."""
    ok = [r for r in run.rows if r["status"] == "ok"
          and (run.folder / r["trial"] / "recording.rrd").is_file()]
    ok.sort(key=lambda r: r["predictor"] != run.study.reference)
    return run.folder / ok[0]["trial"] if ok else None


def plot_map_sequence(folder: Path, path: Path, robot: str = "robot0") -> None:
    """Write one robot's ground truth, observed map, prediction and confidence over time."""
    _save(map_sequence_figure(map_frames(folder, robot), f"{folder.name}, {robot}"), path)


def write_figures(run: StudyRun) -> list[str]:
    """Write the study's PNG figures into its folder; return table.md's notes about them."""
    notes = []
    d = run.folder
    if plot_coverage_energy(run, d / "coverage_energy.png"):
        notes.append("`coverage_energy.png`: team coverage against the share of the team's "
                     "energy budget used, one panel per row of the table above; per method "
                     "the mean over trials (n in the legend) with ± 1 std shaded. A trial "
                     "keeps its final coverage after it ends, so each line ends at the "
                     "table's mean.")
    if plot_budget_bars(run, d / "budget_bars.png"):
        notes.append("`budget_bars.png`: mean team coverage per budget and method, one "
                     "panel per world and size (and other grid axes); ± 1 std where n ≥ 2, "
                     "n on each bar.")
    for axis in numeric_axes(run):
        name = f"coverage_vs_{axis.rsplit('.', 1)[-1]}.png"
        if plot_coverage_vs(run, axis, d / name):
            notes.append(f"`{name}`: mean team coverage against {axis} per method, one panel "
                         "per value of the other axes; ± 1 std where n ≥ 2, n in the legend.")
    trial = _recorded_trial(run)
    if trial is None:
        notes.append("Map / prediction / confidence sequence (Figs. 12-13) skipped: no trial "
                     "of this study was recorded (record the first trial of each cell with "
                     f"`fourcnet study {run.study.path} --record 1`: finished trials run "
                     "again with recording on and keep their results).")
    else:
        plot_map_sequence(trial, d / "map_sequence.png")
        notes.append(f"`map_sequence.png`: ground truth, observed map, prediction and "
                     f"confidence of robot0 over time in `{trial.name}`, with its position, "
                     "path and received trajectories.")
    return notes


def write_report(run: StudyRun) -> None:
    """Write results.csv, the figures and table.md into the study folder (each atomically)."""
    write_bytes_atomic(run.folder / "results.csv", results_csv(run).encode())
    notes = write_figures(run) if run.rows else []
    write_bytes_atomic(run.folder / "table.md", table_markdown(run, notes).encode())

