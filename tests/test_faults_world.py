"""Hostile worlds and teams: budgets at any team size, tiny sensing ranges, worlds without
room for the team, and worlds too large for this machine."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from testbed.app.trial import Trial, TrialConfig

# One control tick's energy at the planner's top speed (1 m/s) and the 10 Hz control rate.
STEP_ENERGY = 1.0 * 1.0 * 0.1


def _overshoots(cfg: TrialConfig, out: Path) -> list[float]:
    s = Trial(cfg, out_root=out).run()
    return [r["energy_used"] - r["energy_budget"] for r in s["robots"]]


def test_32_robots_end_within_their_budgets(tmp_path: Path) -> None:
    # 32 robots on 15 x 15 m have budgets of a few ticks; before, most ended above them by
    # the braking tick (up to 0.09, 9 %). Passive pushes by teammates stay far below a step.
    over = _overshoots(TrialConfig(robots=32, max_time=8.0, record=False), tmp_path)
    assert max(over) <= 0.25 * STEP_ENERGY, over


def test_explicit_budget_of_one_is_kept(tmp_path: Path) -> None:
    cfg = TrialConfig(budget_energy=1.0, max_time=10.0, record=False)
    over = _overshoots(cfg, tmp_path)
    assert max(over) <= 0.0, over


def _cli(*flags: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "testbed.cli", "run", "--no-record", "--no-progress", *flags],
        capture_output=True, text=True, timeout=timeout,
    )


def test_lidar_range_below_one_cell_is_a_config_error(tmp_path: Path) -> None:
    proc = _cli("--out", str(tmp_path / "out"), "--max-time", "1",
                "--sim.world.lidar.range-max", "0.05")
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "lidar.range_max = 0.05" in lines[0] and ">= 0.1 m" in lines[0]


def test_planner_sensing_radius_below_one_cell_runs(tmp_path: Path) -> None:
    proc = _cli("--out", str(tmp_path / "out"), "--max-time", "1",
                "--planning.utility.sensor-range", "0.05")
    assert proc.returncode == 0, proc.stderr


def test_no_room_for_one_robot_says_what_to_change() -> None:
    import numpy as np

    from testbed.core.config import ConfigError
    from testbed.core.maps import GridMap
    from testbed.world.starts import start_poses

    obstacles = np.ones((20, 20), dtype=bool)
    obstacles[10, 10] = False  # one free cell, too tight for a Jackal
    grid = GridMap(heights=np.zeros((20, 20), np.float32), obstacles=obstacles, resolution=0.1)
    with pytest.raises(ConfigError) as err:
        start_poses(grid, 1, "opposite", np.random.default_rng(0))
    msg = str(err.value)
    assert "only 0" not in msg and "fewer robots" not in msg, msg
    assert "no robot fits" in msg and "1 of its 400 cells are free" in msg
    assert "TerrainConfig.size" in msg and "ObstacleConfig.fraction" in msg
    grid = GridMap(heights=np.zeros((40, 40), np.float32), obstacles=np.zeros((40, 40), bool),
                   resolution=0.1)
    with pytest.raises(ConfigError, match=r"robots = 5000 but only 784 cells .* robots <= 784"):
        start_poses(grid, 5000, "opposite", np.random.default_rng(0))
