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
        *COLUMNS, *extra, "status", *RESULTS, "robots_tipped", "robots_gave_up", "sim_time",
        "wall_s", "trial", "error",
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


def _figure(ncols: int, nrows: int = 1, w: float = 4.2, h: float = 3.2):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w * ncols, h * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _save(fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    write_bytes_atomic(path, buf.getvalue())


def _panels(run: StudyRun) -> list[tuple[str, str]]:
    return list(dict.fromkeys((r["world"], r["size"]) for r in run.rows if r["status"] == "ok"))


def _energy_curve(folder: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """Return (team energy used, team coverage %) of a trial's metrics.jsonl, or None."""
    try:
        text = (folder / "metrics.jsonl").read_text()
    except OSError:
        return None
    xs, ys = [], []
    for line in text.splitlines():
        try:
            m = json.loads(line)
            xs.append(float(sum(m["energy_used"])))
            ys.append(float(m["team_coverage"]))
        except (ValueError, KeyError, TypeError):
            continue
    if len(xs) < 2:
        return None
    return np.maximum.accumulate(np.asarray(xs)), np.asarray(ys)


def plot_coverage_energy(run: StudyRun, path: Path) -> bool:
    """Write team coverage against team energy used (Eq. 1), mean per method; False if empty.

    One panel per world and size; each trial's curve is interpolated onto a shared energy
    axis and averaged over the trials that reached that energy.
    """
    panels, methods = _panels(run), _methods(run)
    curves: dict[tuple, list] = {}
    for r in run.rows:
        if r["status"] == "ok":
            c = _energy_curve(run.folder / r["trial"])
            if c is not None:
                curves.setdefault((r["world"], r["size"], r["predictor"]), []).append(c)
    if not curves:
        return False
    fig, axes = _figure(len(panels))
    for ax, (world, size) in zip(axes[0], panels, strict=True):
        top = max((c[0][-1] for k, cs in curves.items() if k[:2] == (world, size) for c in cs),
                  default=0.0)
        grid = np.linspace(0.0, max(top, 1e-9), 80)
        for m in methods:
            cs = curves.get((world, size, m), [])
            if not cs:
                continue
            ys = np.stack([np.where((grid >= x[0]) & (grid <= x[-1]), np.interp(grid, x, y), np.nan)
                           for x, y in cs])
            keep = np.isfinite(ys).any(axis=0)
            with np.errstate(all="ignore"):
                mean = np.nanmean(ys[:, keep], axis=0)
            ax.plot(grid[keep], mean, label=f"{m} ({len(cs)})")
        ax.set_title(f"{world} {size} m")
        ax.set_xlabel("team energy used (Eq. 1)")
        ax.set_ylabel("team coverage (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    _save(fig, path)
    return True


def _bars(ax, groups: list[str], methods: list[str], vals: dict[tuple[str, str], list]) -> None:
    width = 0.8 / max(len(methods), 1)
    x = np.arange(len(groups))
    for j, m in enumerate(methods):
        means = [np.mean(vals.get((g, m), [np.nan])) for g in groups]
        errs = [np.std(vals[(g, m)], ddof=1) if len(vals.get((g, m), [])) > 1 else 0.0
                for g in groups]
        ax.bar(x + (j - (len(methods) - 1) / 2) * width, means, width, yerr=errs, label=m,
               capsize=2)
    ax.set_xticks(x, groups)


def plot_budget_bars(run: StudyRun, path: Path) -> bool:
    """Write bars of mean ± std team coverage per budget and method; False if nothing ran."""
    panels, methods = _panels(run), _methods(run)
    if not panels:
        return False
    budgets = list(dict.fromkeys(r["budget"] for r in run.rows))
    fig, axes = _figure(len(panels))
    for ax, (world, size) in zip(axes[0], panels, strict=True):
        vals: dict[tuple[str, str], list] = {}
        for r in run.rows:
            if r["status"] == "ok" and (r["world"], r["size"]) == (world, size):
                vals.setdefault((r["budget"], r["predictor"]), []).append(r["team_coverage"])
        _bars(ax, budgets, methods, vals)
        ax.set_title(f"{world} {size} m")
        ax.set_xlabel("budget")
        ax.set_ylabel("team coverage (%)")
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7)
    _save(fig, path)
    return True


def numeric_axes(run: StudyRun) -> list[str]:
    """Return the grid axes other than seed with several numeric values (robots, CSP, ...)."""
    out = []
    for axis, values in run.study.axes:
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        if axis != "seed" and len(values) > 1 and numeric:
            out.append(axis)
    return out


def plot_coverage_vs(run: StudyRun, axis: str, path: Path) -> bool:
    """Write mean ± std team coverage against a numeric grid axis, per method."""
    methods = _methods(run)
    vals: dict[tuple[float, str], list] = {}
    for r in run.rows:
        if r["status"] == "ok":
            vals.setdefault((float(r[axis]), r["predictor"]), []).append(r["team_coverage"])
    if not vals:
        return False
    xs = sorted({x for x, _ in vals})
    fig, axes = _figure(1)
    ax = axes[0][0]
    for m in methods:
        pts = [(x, vals[(x, m)]) for x in xs if (x, m) in vals]
        if pts:
            ax.errorbar([p[0] for p in pts], [np.mean(p[1]) for p in pts],
                        yerr=[np.std(p[1], ddof=1) if len(p[1]) > 1 else 0.0 for p in pts],
                        marker="o", capsize=3, label=m)
    ax.set_xlabel(axis)
    ax.set_ylabel("team coverage (%)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    _save(fig, path)
    return True


def _recorded_trial(run: StudyRun) -> Path | None:
    """Return the folder of the trial shown in the map sequence (reference method first)."""
    ok = [r for r in run.rows if r["status"] == "ok"
          and (run.folder / r["trial"] / "recording.rrd").is_file()]
    ok.sort(key=lambda r: r["predictor"] != run.study.reference)
    return run.folder / ok[0]["trial"] if ok else None


def plot_map_sequence(folder: Path, path: Path, robot: str = "robot0") -> None:
    """Write one robot's observed map, prediction and confidence at a few times (Figs. 12-13).

    Read from the trial's recording.rrd; each frame is the image shown at that time (a map is
    logged only when it changed).
    """
    from testbed.app.rrd import latest_at, read_image_series

    rrd = folder / "recording.rrd"
    series = {}
    for kind in ("observed", "predicted", "confidence"):
        try:
            series[kind] = read_image_series(rrd, f"robots/{robot}/{kind}", "sim_time")
        except KeyError:
            continue
    if "observed" not in series:
        raise KeyError(f"{rrd}: no robots/{robot}/observed images")
    t_obs = series["observed"][0]
    times = np.linspace(t_obs[0], t_obs[-1], min(SEQUENCE_FRAMES, len(t_obs)))
    fig, axes = _figure(len(times), len(series), w=2.4, h=2.4)
    for i, (kind, (ts, imgs)) in enumerate(series.items()):
        for j, t in enumerate(times):
            ax = axes[i][j]
            img = latest_at(ts, imgs, t)
            if img is not None:
                ax.imshow(img, cmap="gray", vmin=0, vmax=255, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(f"t = {t:.0f} s", fontsize=9)
            if j == 0:
                ax.set_ylabel(kind)
    fig.suptitle(f"{folder.name}, {robot}", fontsize=9)
    _save(fig, path)


def write_figures(run: StudyRun) -> list[str]:
    """Write the study's PNG figures into its folder; return table.md's notes about them."""
    notes = []
    d = run.folder
    if plot_coverage_energy(run, d / "coverage_energy.png"):
        notes.append("`coverage_energy.png`: team coverage against team energy used, per "
                     "method (mean over trials), one panel per world and size.")
    if plot_budget_bars(run, d / "budget_bars.png"):
        notes.append("`budget_bars.png`: mean ± std team coverage per budget and method.")
    for axis in numeric_axes(run):
        name = f"coverage_vs_{axis.rsplit('.', 1)[-1]}.png"
        if plot_coverage_vs(run, axis, d / name):
            notes.append(f"`{name}`: mean ± std team coverage against {axis}, per method.")
    trial = _recorded_trial(run)
    if trial is None:
        notes.append("Map / prediction / confidence sequence (Figs. 12-13) skipped: no trial "
                     "of this study was recorded (set `record = true` in [base], or record "
                     "one trial with `fourcnet run`).")
    else:
        plot_map_sequence(trial, d / "map_sequence.png")
        notes.append(f"`map_sequence.png`: observed map, prediction and confidence of "
                     f"robot0 over time in `{trial.name}`.")
    return notes


def write_report(run: StudyRun) -> None:
    """Write results.csv, the figures and table.md into the study folder (each atomically)."""
    write_bytes_atomic(run.folder / "results.csv", results_csv(run).encode())
    notes = write_figures(run) if run.rows else []
    write_bytes_atomic(run.folder / "table.md", table_markdown(run, notes).encode())

