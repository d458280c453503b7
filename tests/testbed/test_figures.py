"""Study figures: the numbers each picture draws, on synthetic trials whose picture is known."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.container import ErrorbarContainer

from testbed.app.study import StudyRun, load_study, report
from testbed.core.maps import GridMap

PNG = b"\x89PNG\r\n\x1a\n"


def _study(tmp_path: Path, grid: str) -> object:
    path = tmp_path / "synthetic.toml"
    path.write_text(f'[study]\nname = "synthetic"\nreference = "oracle"\n\n[grid]\n{grid}\n')
    return load_study(path)


def _trial(folder: Path, shares: list[float], coverage: list[float], robots: int = 2,
           budget: float = 5.0) -> None:
    """Write a trial folder: metrics rows at the given budget shares and coverages (%)."""
    folder.mkdir(parents=True)
    team = robots * budget
    with open(folder / "metrics.jsonl", "w") as f:
        for k, (s, c) in enumerate(zip(shares, coverage, strict=True)):
            f.write(json.dumps({"tick": k, "sim_time": float(k), "team_coverage": c,
                                "energy_used": [s * team / robots] * robots}) + "\n")
    summary = {"team_coverage": coverage[-1], "team_energy_used": shares[-1] * team,
               "initial_coverage": 5.0,
               "robots": [{"energy_budget": budget} for _ in range(robots)]}
    (folder / "summary.json").write_text(json.dumps(summary))


def _row(method: str, budget: str, seed: int, coverage: float, **extra) -> dict:
    name = f"{method}__w-6x6__{budget}__s{seed}" + "".join(f"__{v}" for v in extra.values())
    return {"predictor": method, "world": "w", "size": "6x6", "budget": budget,
            "layout": "opposite", "seed": seed, "status": "ok", "team_coverage": coverage,
            "trial": name, **extra}


def _energy_run(tmp_path: Path, budgets: tuple[str, ...] = ("medium",)) -> StudyRun:
    """npe: three trials ending at 50 %, 80 % and 100 % of the budget with 60, 30 and 15 %
    coverage (mean 35); oracle: three full-budget trials with 30, 32, 34 % (mean 32)."""
    study = _study(tmp_path, f'predictor = ["npe", "oracle"]\nbudget = {json.dumps(budgets)}\n'
                             "seed = [0, 1, 2]")
    folder = tmp_path / "synthetic"
    rows = []
    for b in budgets:
        for seed, (end, cov) in enumerate([(0.5, 60.0), (0.8, 30.0), (1.0, 15.0)]):
            r = _row("npe", b, seed, cov)
            _trial(folder / r["trial"], [0.1, end / 2, end], [8.0, cov / 2, cov])
            rows.append(r)
        for seed, cov in enumerate([30.0, 32.0, 34.0]):
            r = _row("oracle", b, seed, cov)
            _trial(folder / r["trial"], [0.2, 0.6, 1.0], [10.0, 20.0, cov])
            rows.append(r)
    return StudyRun(study, folder, [], rows)


def test_coverage_energy_curves_end_at_the_table_means(tmp_path):
    run = _energy_run(tmp_path)
    (panel,) = report.energy_panels(run)
    npe, oracle = panel.series
    assert (npe.method, oracle.method) == ("npe", "oracle")
    # Every trial counts at every x: the early-ending ones hold their final coverage.
    assert (npe.n == 3).all() and (oracle.n == 3).all()
    assert npe.x[0] == 0.0 and npe.x[-1] == 1.0
    assert npe.mean[-1] == pytest.approx(35.0) and oracle.mean[-1] == pytest.approx(32.0)
    assert npe.std[-1] == pytest.approx(np.std([60.0, 30.0, 15.0], ddof=1))
    assert npe.mean[0] == pytest.approx(5.0)  # the summary's initial coverage at no energy
    table = report.table_markdown(run)
    assert "35.0 ± 22.9 (n=3)" in table and "32.0 ± 2.0 (n=3)" in table
    # Past x = 0.5 the first npe trial is flat at its 60 %.
    half = np.searchsorted(npe.x, 0.5)
    later = npe.x > 0.85
    expect = (60.0 + 30.0 + np.interp(npe.x[later], [0.5, 1.0], [7.5, 15.0])) / 3
    assert np.allclose(npe.mean[later], expect) and npe.mean[half:].min() >= npe.mean[half]
    assert report.plot_coverage_energy(run, tmp_path / "ce.png")
    assert (tmp_path / "ce.png").read_bytes()[:8] == PNG


def test_coverage_energy_has_one_panel_per_budget(tmp_path):
    run = _energy_run(tmp_path, ("low", "medium"))
    panels = report.energy_panels(run)
    assert [p.title for p in panels] == ["w 6x6 m, low budget", "w 6x6 m, medium budget"]
    for p in panels:
        assert [int(s.n[-1]) for s in p.series] == [3, 3]
        assert p.series[0].mean[-1] == pytest.approx(35.0)
    fig = report.coverage_energy_figure(run)
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in axes] == [p.title for p in panels]
    assert all(ax.get_xlabel() and ax.get_ylabel() for ax in axes)
    labels = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert labels == ["npe (n=3)", "oracle (n=3)"]
    assert "std" in fig.get_suptitle()


def test_a_trial_overshooting_its_budget_still_ends_the_curve_at_its_coverage(tmp_path):
    run = _energy_run(tmp_path)
    over = tmp_path / "synthetic" / run.rows[0]["trial"]
    for p in over.iterdir():
        p.unlink()
    over.rmdir()
    _trial(over, [0.3, 1.02], [20.0, 60.0])
    (panel,) = report.energy_panels(run)
    assert panel.series[0].x[-1] == pytest.approx(1.02)
    assert panel.series[0].mean[-1] == pytest.approx(35.0)


def _caps(ax) -> int:
    """Return how many points of ``ax`` have error bars with caps."""
    return sum(len(cap.get_xdata()) for c in ax.containers if isinstance(c, ErrorbarContainer)
               for cap in c.lines[1]) // 2


def test_budget_bars_show_n_and_no_error_bar_for_one_trial(tmp_path):
    study = _study(tmp_path, 'predictor = ["npe", "oracle"]\nbudget = ["low", "high"]\n'
                             "seed = [0, 1]")
    rows = [_row("npe", "low", 0, 20.0), _row("npe", "low", 1, 24.0),
            _row("oracle", "low", 0, 30.0),  # its second trial failed
            _row("npe", "high", 0, 40.0), _row("npe", "high", 1, 44.0),
            _row("oracle", "high", 0, 50.0), _row("oracle", "high", 1, 54.0)]
    rows.append({**_row("oracle", "low", 1, 0.0), "status": "failed", "team_coverage": None})
    run = StudyRun(study, tmp_path / "synthetic", [], rows)
    (panel,) = report.bar_panels(run)
    assert panel.ticks == ["low", "high"]
    npe, oracle = panel.series
    assert list(npe.mean) == [22.0, 42.0] and list(npe.n) == [2, 2]
    assert list(oracle.n) == [1, 2] and oracle.mean[0] == 30.0 and np.isnan(oracle.std[0])
    fig = report.budget_bars_figure(run)
    ax = fig.axes[0]
    assert _caps(ax) == 3  # npe low, npe high, oracle high; not oracle low (n = 1)
    assert sorted(t.get_text() for t in ax.texts) == ["1", "2", "2", "2"]
    assert ax.get_title() == "w 6x6 m" and ax.get_xlabel() == "energy budget"
    assert report.plot_budget_bars(run, tmp_path / "bars.png")
    assert (tmp_path / "bars.png").read_bytes()[:8] == PNG


def test_coverage_vs_robots_has_integer_ticks_a_title_and_a_panel_per_csp(tmp_path):
    study = _study(tmp_path, 'predictor = ["npe", "oracle"]\nrobots = [2, 3, 4]\n'
                             '"sim.comms.csp" = [0.5, 1.0]\nseed = [0, 1]')
    rows = [_row("npe", "medium", s, 10.0 * r + s + 100 * q, robots=r, **{"sim.comms.csp": q})
            for q in (0.5, 1.0) for r in (2, 3, 4) for s in (0, 1)]
    run = StudyRun(study, tmp_path / "synthetic", [], rows)
    assert report.numeric_axes(run) == ["robots", "sim.comms.csp"]
    panels = report.coverage_vs_panels(run, "robots")
    assert [p.title for p in panels] == ["w 6x6 m, medium budget, csp 0.5",
                                         "w 6x6 m, medium budget, csp 1.0"]
    (s,) = panels[0].series
    assert list(s.x) == [2.0, 3.0, 4.0] and list(s.mean) == [70.5, 80.5, 90.5]
    fig = report.coverage_vs_figure(run, "robots")
    fig.canvas.draw()
    ax = fig.axes[0]
    lo, hi = ax.get_xlim()
    ticks = [t for t in ax.get_xticks() if lo <= t <= hi]
    assert ticks and all(float(t).is_integer() for t in ticks)
    assert ax.get_title() and ax.get_xlabel() == "robots" and "robots" in fig.get_suptitle()
    fig = report.coverage_vs_figure(run, "sim.comms.csp")
    assert list(fig.axes[0].get_xticks()) == [0.5, 1.0]
    assert report.plot_coverage_vs(run, "robots", tmp_path / "vs.png")
    assert (tmp_path / "vs.png").read_bytes()[:8] == PNG


def _recorded(folder: Path) -> GridMap:
    """Write a recorded trial of one robot on a 3 x 2 m map: a light hill and an obstacle."""
    from testbed.app.recording import TrialRecorder

    heights = np.zeros((20, 30), np.float32)
    heights[2:6, 2:8] = 0.25  # a light patch, not an obstacle
    obstacles = np.zeros((20, 30), bool)
    obstacles[12:16, 20:26] = True
    grid = GridMap(heights, obstacles, 0.1)
    truth = grid.image()
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"terrain": {"resolution": 0.1,
                                                                "z_max": 0.3}}))
    poses = [[0.5, 0.4, 0.0], [1.0, 0.8, 0.0], [1.5, 1.2, 0.0]]
    with open(folder / "metrics.jsonl", "w") as f:
        for k, p in enumerate(poses):
            f.write(json.dumps({"sim_time": float(k), "poses": [p]}) + "\n")
    with TrialRecorder(folder / "recording.rrd", "synthetic", ["robot0"]) as rec:
        rec.log_world(grid)
        for k in range(3):
            rec.set_time(k, float(k))
            mask = np.zeros((20, 30), bool)
            mask[:, : 10 * (k + 1)] = True
            traj = np.zeros((20, 30), np.float32)
            traj[10, 5:15] = 1.0
            rec.log_maps("robot0", observed=truth, observed_mask=mask,
                         predicted=np.where(mask, truth, 0.9), confidence=mask * 1.0,
                         trajectories=traj)
    return grid


def test_map_sequence_shows_truth_maps_confidence_position_and_a_key(tmp_path):
    folder = tmp_path / "trial"
    grid = _recorded(folder)
    frames = report.map_frames(folder, frames=3)
    assert list(frames.rows) == ["ground truth", "observed", "predicted", "confidence"]
    assert list(frames.times) == [0.0, 1.0, 2.0]
    north = np.flipud(grid.image())  # images are north-up
    np.testing.assert_allclose(frames.rows["ground truth"][0], north, atol=1 / 255)
    first = frames.rows["observed"][0]
    seen = np.isfinite(first)
    assert seen.sum() == 20 * 10 and seen[:, :10].all()  # NaN = unobserved
    np.testing.assert_allclose(first[seen], north[seen], atol=1 / 215)
    assert frames.rows["predicted"][0][~seen].min() == pytest.approx(0.9, abs=1 / 255)
    assert frames.positions == [(0.5, 0.4), (1.0, 0.8), (1.5, 1.2)]
    assert len(frames.paths[2]) == 3 and frames.extent == (0.0, 3.0, 0.0, 2.0)
    assert frames.trajectories[0].sum() == 10
    fig = report.map_sequence_figure(frames, "synthetic")
    labels = [t.get_text() for ax in fig.axes for t in ax.get_yticklabels()]
    assert {"ground 0 m", "0.3 m", "obstacle", "1 certain"} <= set(labels)
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend == ["unobserved", "received trajectories", "robot0 (position, path)"]
    report.plot_map_sequence(folder, tmp_path / "seq.png")
    assert (tmp_path / "seq.png").read_bytes()[:8] == PNG


class _Flat:
    """A predictor filling unobserved cells with one value, optionally with a confidence."""

    def __init__(self, value: float, confident: bool) -> None:
        self.value, self.confident = value, confident

    def predict(self, observed, mask, trajectories):
        from predictor.base import Prediction

        image = np.where(mask, observed, self.value).astype(np.float32)
        return Prediction(image, mask.astype(np.float32) if self.confident else None)


def test_eval_figure_rows_carry_condition_metrics_and_confidence(tmp_path):
    from predictor import evaluate, metrics

    rng = np.random.default_rng(0)
    truth = rng.uniform(0, 0.6, (8, 16, 16)).astype(np.float32)
    truth[:, 10:, 10:] = 1.0
    mask = np.zeros(truth.shape, bool)
    for i in range(8):
        mask[i, :, : 2 + i] = True
    n_robots = np.array([0, 0, 0, 0, 2, 3, 4, 5])

    def batch_fn(idx, k):
        traj = np.zeros((len(idx), 16, 16), np.float32)
        if k >= 0:
            traj[:, 8, : 4 * (k + 1)] = 1.0
        return truth[idx], np.where(mask[idx], truth[idx], 0.0), mask[idx], traj

    conds = evaluate.conditions(n_robots, (0.5, 1.0))
    methods = {"flat": _Flat(0.3, False), "sure": _Flat(0.9, True)}
    ids = np.arange(100, 108)
    rows = evaluate.figure_rows(methods, batch_fn, conds, ids, 5)
    assert [r.condition for r in rows] == ["1 robot", "1 robot",
                                           "2-6 robots, CSP 50%", "2-6 robots, CSP 50%",
                                           "2-6 robots, CSP 100%"]
    assert [r.sample for r in rows] == [100, 103, 104, 107, 104]
    first = rows[0]
    assert first.label == "sample 100\n1 robot\n12% observed"  # 2 of 16 columns
    expect = metrics.evaluate(np.where(mask[0], truth[0], 0.3)[None], truth[0], mask[0],
                              fsim_metric=False)
    assert first.scores["flat"]["mse"] == pytest.approx(expect["mse_unobserved"][0])
    assert first.scores["flat"]["oiou"] == pytest.approx(expect["oiou_unobserved"][0])
    assert list(first.confidence) == ["sure"]
    assert rows[4].trajectories.sum() == 8  # CSP 100 %: the second trajectory image
    assert evaluate.figure_columns(rows, list(methods)) == [
        ("input", ""), ("prediction", "flat"), ("prediction", "sure"), ("confidence", "sure"),
        ("truth", "")]
    evaluate.figure_grid(rows, list(methods), tmp_path / "figure.png")
    assert (tmp_path / "figure.png").read_bytes()[:8] == PNG
