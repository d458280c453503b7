"""D_MT generation: determinism, split, line of sight, coverage, trajectories and CSP."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import ndimage

from predictor.data import MapDataset, generate, make_map_samples, split_maps
from predictor.data.presets import DataPreset
from tests.predictor.data.conftest import SEED, TINY
from tests.predictor.data.reference import sight_violations


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.glob("shard-*/*"))}


def test_same_seed_same_bytes_whatever_the_workers(tiny_dir: Path, tmp_path: Path) -> None:
    one = generate(tmp_path / "w1", TINY, seed=SEED, workers=1, progress=False)
    two = MapDataset(tiny_dir, split="all").manifest
    assert [s["sha256"] for s in one["shards"]] == [s["sha256"] for s in two["shards"]]
    assert _files(tmp_path / "w1") == _files(tiny_dir)
    assert one["split"] == two["split"] and one["key"] == two["key"]


def test_ray_tasks_write_the_same_shards_as_local_workers(tiny_dir: Path, tmp_path: Path) -> None:
    import ray  # the dev extra that `make install` installs

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        on_ray = generate(tmp_path / "ray", TINY, seed=SEED, progress=False, ray="auto")
    finally:
        ray.shutdown()
    local = MapDataset(tiny_dir, split="all").manifest
    assert [s["sha256"] for s in on_ray["shards"]] == [s["sha256"] for s in local["shards"]]
    assert _files(tmp_path / "ray") == _files(tiny_dir)


def test_make_map_samples_is_deterministic_and_seeded() -> None:
    a, b = make_map_samples(TINY, 7, 2), make_map_samples(TINY, 7, 2)
    other = make_map_samples(TINY, 8, 2)
    assert len(a) == TINY.samples_per_map
    for x, y in zip(a, b, strict=True):
        for k in x:
            np.testing.assert_array_equal(x[k], y[k])
    assert not np.array_equal(a[0]["truth"], other[0]["truth"])


def test_split_is_by_map_and_disjoint(tiny_dir: Path) -> None:
    train, test = MapDataset(tiny_dir, "train"), MapDataset(tiny_dir, "test")
    m = train.manifest
    train_maps = set(train.batch(np.arange(len(train)))["map_id"].tolist())
    test_maps = set(test.batch(np.arange(len(test)))["map_id"].tolist())
    assert train_maps and test_maps and not train_maps & test_maps
    assert test_maps == set(m["split"]["test_maps"])
    assert len(train) == m["counts"]["train"] and len(test) == m["counts"]["test"]
    assert len(train) + len(test) == m["counts"]["total"] == TINY.count
    np.testing.assert_array_equal(split_maps(SEED, 6, 0.2), m["split"]["test_maps"])


def test_masks_are_line_of_sight_discs_along_the_own_path(tiny_all: MapDataset) -> None:
    r = TINY.lidar_range_cells
    for s in tiny_all:
        obstacles = s["truth"] == 255
        assert s["own_path"].any() and not (s["own_path"] & obstacles).any()
        assert (s["observed"] | ~s["own_path"]).all()  # every pose sees its own cell
        assert sight_violations(obstacles, s["own_path"], s["observed"], r) == (0, 0)


def test_sight_reference_catches_cells_behind_obstacles(tiny_all: MapDataset) -> None:
    s = tiny_all[0]
    grown = ndimage.binary_dilation(s["observed"], iterations=3)
    far, blind = sight_violations(s["truth"] == 255, s["own_path"], grown, TINY.lidar_range_cells)
    assert far > 0
    wall = np.zeros((9, 9), dtype=bool)
    wall[:, 4] = True
    path = np.zeros_like(wall)
    path[4, 1] = True
    seen = np.zeros_like(wall)
    seen[4, 1:6] = True  # (4, 5) lies behind the wall cell (4, 4)
    assert sight_violations(wall, path, seen, 6.0) == (0, 1)


def test_coverage_within_the_preset_bounds(tiny_all: MapDataset) -> None:
    disc = np.pi * TINY.lidar_range_cells**2 / TINY.cells**2  # one pose's largest gain
    cov = tiny_all.batch(np.arange(len(tiny_all)))
    share = cov["observed"].mean(axis=(1, 2))
    np.testing.assert_allclose(cov["coverage"], share, atol=1e-6)
    assert (share >= TINY.coverage_min).all()
    assert (share <= TINY.coverage_max + disc).all()


def test_trajectories_avoid_obstacles_and_match_team_size(tiny_all: MapDataset) -> None:
    b = tiny_all.batch(np.arange(len(tiny_all)))
    full = b["trajectories"][:, tiny_all.csp_index(1.0)]
    assert not (full & (b["truth"] == 255)).any()
    for n, traj in zip(b["n_robots"], b["trajectories"], strict=True):
        if n == 0:
            assert not traj.any()
        else:
            assert TINY.robots_min <= n <= TINY.robots_max and traj[-1].any()
    assert (b["n_robots"] > 0).any()
    # Thinned images only hold cells of the unthinned one.
    assert not (b["trajectories"][:, :2] & ~full[:, None]).any()


def test_csp_thinning_keeps_a_binomial_share() -> None:
    preset = DataPreset(
        name="csp",
        cells=32,
        world_size=7.5,
        count=8,
        shard_size=4,
        samples_per_map=4,
        single_robot_fraction=0.0,
        robots_min=6,
        coverage_max=0.1,
    )
    n, kept = 0, np.zeros(len(preset.csp))
    for m in range(2):
        for s in make_map_samples(preset, 11, m):
            t = s["trajectories"]  # [CSP 0.25, 0.5, 1.0]
            n += int(t[2].sum())
            kept += t.sum(axis=(1, 2))
    assert kept[2] == n
    for q, k in zip(preset.csp, kept, strict=True):
        bound = 4.0 * np.sqrt(q * (1 - q) / n) + 1e-12
        assert abs(k / n - q) <= bound, (q, k, n)
    assert n > 300  # enough trajectory cells for the bound to mean something
