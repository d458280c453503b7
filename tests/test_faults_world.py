"""Hostile worlds and teams: tiny sensing ranges, worlds without
room for the team, and worlds too large for this machine."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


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


def test_huge_world_is_refused_before_it_is_built(tmp_path: Path) -> None:
    proc = _cli("--out", str(tmp_path / "out"), "--terrain.size", "200", "200",
                "--terrain.max-memory", "1.0", timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    msg = lines[0]
    assert "200 x 200 m world at 0.1 m (4,000,000 cells" in msg and "GB" in msg, msg
    assert "TerrainConfig.max_memory" in msg and "coarser TerrainConfig.resolution (0.5 m" in msg


def test_huge_world_file_is_refused_naming_a_crop(tmp_path: Path) -> None:
    import numpy as np

    path = tmp_path / "w.npz"
    mask = np.zeros((300, 300), dtype=bool)
    mask[::2, ::2] = True  # 22,500 one-cell obstacles
    np.savez(path, heights=np.zeros((300, 300), np.float32), obstacles=mask,
             resolution=np.float64(0.1))
    proc = _cli("--out", str(tmp_path / "out"), "--terrain.file", str(path),
                "--terrain.max-memory", "0.05", timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "resample the file to coarser cells or crop it" in proc.stderr


def test_guard_uses_the_available_memory(monkeypatch: pytest.MonkeyPatch) -> None:
    from testbed.world import resources
    from testbed.world.terrain import TerrainConfig

    monkeypatch.setattr(resources, "available_memory", lambda: 2e8)
    assert TerrainConfig().check_resources(3).memory < 2e8  # the paper's world fits
    with pytest.raises(resources.ResourceError, match="0.2 GB of available memory"):
        TerrainConfig(size=(100.0, 100.0)).check_resources(3)


def test_slow_builds_print_their_stages(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    from testbed.world import resources
    from testbed.world.terrain import TerrainConfig, generate_terrain

    monkeypatch.setattr(resources, "PROGRESS_SECONDS", -1.0)
    generate_terrain(TerrainConfig(size=(8.0, 8.0)), 0)
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("fourcnet: world: building the terrain (whole world: 6,400 cells")
    assert any("obstacles placed in" in x for x in lines) and len(lines) == 4, lines
    monkeypatch.setattr(resources, "PROGRESS_SECONDS", 5.0)
    generate_terrain(TerrainConfig(size=(8.0, 8.0)), 1)
    assert capsys.readouterr().err == ""


def test_draw_cells_match_a_full_listing() -> None:
    import numpy as np

    from testbed.world.placement import _CellSet

    rng = np.random.default_rng(0)
    mask = rng.uniform(size=(37, 53)) < 0.6
    cells = _CellSet(mask)
    for _ in range(50):
        r, c = rng.integers(0, 30), rng.integers(0, 45)
        sl = (slice(r, r + int(rng.integers(1, 8))), slice(c, c + int(rng.integers(1, 9))))
        mask[sl] = rng.uniform(size=mask[sl].shape) < 0.3
        cells.update(sl, mask[sl])
        listing = np.flatnonzero(mask)
        assert cells.size == listing.size
        for k in rng.integers(0, listing.size, 10):
            assert cells[int(k)] == listing[k]


def test_file_world_obstacles_are_unchanged(tmp_path: Path) -> None:
    import numpy as np
    from scipy import ndimage

    from testbed.app.worlds import trial_config
    from testbed.world.obstacles import rasterize
    from testbed.world.terrain import generate_terrain
    from testbed.world.terrain_file import obstacles_from_mask

    rng = np.random.default_rng(1)
    mask = ndimage.gaussian_filter(rng.standard_normal((120, 90)), 3) > 0.15
    heights = rng.uniform(0, 0.3, mask.shape).astype(np.float32)
    path = tmp_path / "w.npz"
    np.savez(path, heights=heights, obstacles=mask, resolution=np.float64(0.1))
    cfg = trial_config({"terrain": {"file": str(path)}})
    terrain = generate_terrain(cfg.terrain, 0)
    before = obstacles_from_mask(mask, terrain.grid.heights, 0.1, cfg.terrain.obstacles.height)
    assert len(before) == len(terrain.obstacles)
    for a, b in zip(before, terrain.obstacles, strict=True):
        assert (a.z_bottom, a.z_top) == (b.z_bottom, b.z_top)
        assert all(np.array_equal(p, q) for p, q in zip(a.pieces, b.pieces, strict=True))
    assert np.array_equal(rasterize(terrain.obstacles, mask.shape, 0.1), mask)
    assert np.array_equal(terrain.grid.obstacles, mask)


def test_passable_components_kept_locally_match_a_full_labelling() -> None:
    # The join check's passable space is updated around each obstacle; its component sizes
    # must be those of labelling the whole grid again, for splits and non-splits alike.
    import numpy as np
    from scipy import ndimage

    from testbed.world.placement import _Passable

    rng = np.random.default_rng(7)
    blocked = np.zeros((90, 120), dtype=bool)
    blocked[[0, -1], :] = blocked[:, [0, -1]] = True
    space = _Passable(blocked.copy())
    paths = set()
    for _ in range(400):
        h, w = rng.integers(1, 12, size=2)
        r, c = rng.integers(0, 90 - h), rng.integers(0, 120 - w)
        grown = rng.uniform(size=(h, w)) < 0.8
        sl = (slice(r, r + h), slice(c, c + w))
        largest, newly, change = space.test(sl, grown)
        expect = blocked.copy()
        expect[sl] |= grown
        labels, n = ndimage.label(~expect)
        sizes = np.bincount(labels.ravel())[1:]
        assert largest == (int(sizes.max()) if n else 0)
        assert newly == int((grown & ~blocked[sl]).sum())
        if rng.uniform() < 0.7:  # commit most, so the grid fills and components split
            space.commit(change)
            blocked = expect
            paths.add(change[0])
            assert sorted(space.sizes[space.sizes > 0]) == sorted(sizes[sizes > 0])
            assert np.array_equal(space.blocked, blocked)
    assert paths >= {"local", "full"}


# One control tick's energy at the wheels' top speed (2 m/s, testbed.world.jackal.MAX_SPEED)
# and the 10 Hz control rate, with Eq. 1's w = 1.
STEP_ENERGY = 1.0 * 2.0 * 0.1


def _overshoots(cfg, out: Path) -> tuple[list[float], list[float]]:
    from testbed.app.trial import Trial

    s = Trial(cfg, out_root=out).run()
    over = [r["energy_used"] - r["energy_budget"] for r in s["robots"]]
    return over, [r["distance_passive"] for r in s["robots"]]


def test_32_robots_end_within_one_step_of_their_budgets(tmp_path: Path) -> None:
    from testbed.app.trial import TrialConfig

    # 32 robots on 15 x 15 m have budgets of 0.94, a few ticks each, and crowd each other:
    # a stopped robot can be pushed tenths of a metre by teammates (0.38 m on seed 2). Pushes
    # are not its own driving and are not charged; they show as distance_passive.
    s_cfg = TrialConfig(robots=32, max_time=8.0, record=False, seed=2)
    over, passive = _overshoots(s_cfg, tmp_path)
    assert len(over) == 32
    assert max(over) <= STEP_ENERGY, over
    assert sum(passive) > 0.0, passive


def test_explicit_budget_is_kept_within_one_step(tmp_path: Path) -> None:
    from testbed.app.trial import TrialConfig

    over, _ = _overshoots(TrialConfig(budget_energy=1.0, max_time=10.0, record=False), tmp_path)
    assert max(over) <= STEP_ENERGY, over
