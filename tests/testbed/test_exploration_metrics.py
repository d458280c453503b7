"""What exploration could have done: sweep limit, efficiency, overlap, where energy goes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from testbed.app.trial import overlap_share, sweep_limit
from testbed.app.worlds import trial_config


@pytest.fixture
def trial(small_trial):
    """Return the shared small trial (tests/conftest.py): read only."""
    return small_trial.trial


def test_sweep_limit_is_the_initial_view_plus_two_ranges_per_metre():
    cfg = trial_config({"robots": 3, "terrain": {"size": [15.0, 15.0]}})
    # 30 m of path (3 x 10 energy at w = 1) sweeping 3 m wide over 225 m^2 = 40 %.
    assert sweep_limit(cfg, 9.0, [10.0, 10.0, 10.0]) == pytest.approx(49.0)
    assert sweep_limit(cfg, 9.0, [1000.0] * 3) == 100.0


def test_overlap_counts_cells_seen_by_two_robots():
    a = np.zeros((10, 10), bool)
    b = np.zeros((10, 10), bool)
    a[:, :6] = True
    b[:, 4:] = True
    assert overlap_share([a, b]) == pytest.approx(20.0)
    assert overlap_share([a]) == 0.0


def test_summary_reports_limit_efficiency_overlap_and_energy_split(trial):
    s = json.loads((trial.run_dir / "summary.json").read_text())
    assert s["sweep_limit"] == pytest.approx(trial.sweep_limit)
    assert s["initial_coverage"] < s["team_coverage"] <= s["sweep_limit"] + 1e-6
    assert s["efficiency"] == pytest.approx(100 * s["team_coverage"] / s["sweep_limit"])
    assert 0.0 <= s["overlap"] < s["team_coverage"]
    used = sum(r["energy_used"] for r in s["robots"])
    assert s["team_energy_used"] == pytest.approx(used)
    assert s["coverage_per_energy"] == pytest.approx(s["team_coverage"] / used)
    e = s["energy"]
    assert e["distance"] + e["climbing"] == pytest.approx(used, rel=1e-6)
    for key in ("climbing", "abandoned_goals", "seen_ground"):
        assert 0.0 <= e[key] <= used
    for r in s["robots"]:
        assert r["energy_seen_ground"] <= r["energy_used"] + 1e-9
        assert r["energy_climbing"] == pytest.approx(2.0 * r["climbed"])
    rows = [json.loads(x) for x in (trial.run_dir / "metrics.jsonl").read_text().splitlines()]
    assert rows[-1]["team_energy_used"] <= used + 1e-9
    assert all("overlap" in r for r in rows)
