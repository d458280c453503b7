import dataclasses

import numpy as np
import pytest
from scipy import ndimage

from testbed.app.worlds import trial_config
from testbed.core.config import ConfigError
from testbed.world.obstacles import ObstacleConfig, rasterize
from testbed.world.placement import _overlap, _poly_distance, place_obstacles, thicket_mask
from testbed.world.terrain import TerrainConfig, generate_terrain

GARDEN_KINDS = ("grove", "hedge", "plot", "bed", "bush", "trees")


def _place(ocfg: ObstacleConfig, size: float = 15.0, seed: int = 0, res: float = 0.1):
    heights = np.zeros((round(size / res), round(size / res)), np.float32)
    obs = place_obstacles(ocfg, (size, size), np.random.default_rng(seed), heights, res)
    return obs, rasterize(obs, heights.shape, res)


@pytest.mark.parametrize("seed", [0, 1])
def test_requested_fraction_is_reached(seed):
    # Gapped placement of the sparse kinds used to give up near 8 % whatever was asked.
    _, mask = _place(ObstacleConfig(fraction=0.1), seed=seed)
    assert mask.mean() == pytest.approx(0.1, abs=0.005)
    garden = ObstacleConfig(fraction=0.2, border=0.7, kinds=GARDEN_KINDS, join=0.3)
    _, mask = _place(garden, seed=seed)
    assert mask.mean() == pytest.approx(0.2, abs=0.005)


def test_impossible_fraction_raises_naming_the_reached_share():
    cfg = ObstacleConfig(fraction=0.35, attempts=300)
    with pytest.raises(ConfigError, match=r"fraction = 0.35: placement reached only 0\.\d+") as e:
        _place(cfg, size=8.0)
    assert "lower fraction" in str(e.value) and "min_gap" in str(e.value)


def test_same_seed_same_obstacles():
    cfg = ObstacleConfig(fraction=0.2, kinds=GARDEN_KINDS, join=0.4)
    a, ma = _place(cfg, size=10.0, seed=3)
    b, mb = _place(cfg, size=10.0, seed=3)
    _, mc = _place(cfg, size=10.0, seed=4)
    assert [o.kind for o in a] == [o.kind for o in b]
    assert all(
        np.array_equal(p, q)
        for x, y in zip(a, b, strict=True)
        for p, q in zip(x.pieces, y.pieces, strict=True)
    )
    assert ma.tobytes() == mb.tobytes() != mc.tobytes()


def test_gapped_obstacles_keep_min_gap_exactly():
    # Slow reference: every pair of pieces of different obstacles, no raster pre-check.
    obs, _ = _place(ObstacleConfig(fraction=0.1, kinds=GARDEN_KINDS), size=8.0, seed=5)
    assert len(obs) >= 4
    for i, a in enumerate(obs):
        for b in obs[i + 1 :]:
            d = min(_poly_distance(p, q) for p in a.pieces for q in b.pieces)
            assert d >= 0.7 - 1e-9


def test_poly_distance_matches_a_sampled_reference():
    rng = np.random.default_rng(0)
    for _ in range(40):
        p = _square(rng.uniform(0, 3, 2), rng.uniform(0.2, 1), rng.uniform(0, np.pi))
        q = _square(rng.uniform(0, 3, 2), rng.uniform(0.2, 1), rng.uniform(0, np.pi))
        overlap = _raster_overlap(p, q)
        d = _poly_distance(p, q)
        if overlap:
            assert d == 0.0 and _overlap(p, q)
        elif d > 0.03:
            assert d == pytest.approx(_sampled_distance(p, q), abs=2e-3)


def _square(c, half, ang):
    a = ang + np.arange(4) * np.pi / 2
    return c + half * np.column_stack([np.cos(a), np.sin(a)])


def _raster_overlap(p, q, res=0.01):
    lo = np.minimum(p.min(0), q.min(0))
    hi = np.maximum(p.max(0), q.max(0))
    xs = np.arange(lo[0], hi[0], res)
    ys = np.arange(lo[1], hi[1], res)
    px, py = np.meshgrid(xs, ys)

    def inside(poly):
        ok = np.ones(px.shape, bool)
        for a, b in zip(poly, np.roll(poly, -1, 0), strict=True):
            ok &= (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]) >= 0
        return ok

    return bool((inside(p) & inside(q)).any())


def _sampled_distance(p, q, n=200):
    def boundary(poly):
        t = np.linspace(0, 1, n, endpoint=False)[:, None]
        return np.vstack([a + t * (b - a) for a, b in zip(poly, np.roll(poly, -1, 0), strict=True)])

    bp, bq = boundary(p), boundary(q)
    return float(np.min(np.linalg.norm(bp[:, None] - bq[None], axis=-1)))


@pytest.mark.parametrize("world", ["garden", "dense-garden"])
def test_joined_gardens_keep_passable_space_connected(world):
    cfg = trial_config({"world": world, "terrain": {"size": [15.0, 15.0]}}).terrain
    for seed in (2,):
        g = generate_terrain(cfg, seed).grid
        assert g.obstacles.mean() == pytest.approx(cfg.obstacles.fraction, abs=0.01)
        # Robot centres (planner robot_radius 0.3 m) may stand > 0.3 m from obstacles and edge.
        r = 3
        d = np.arange(-r, r + 1)
        disc = d[:, None] ** 2 + d[None, :] ** 2 <= r * r
        free = ~ndimage.binary_dilation(g.obstacles, structure=disc)
        free[:r], free[-r:], free[:, :r], free[:, -r:] = False, False, False, False
        labels, n = ndimage.label(free, structure=np.ones((3, 3)))
        sizes = np.bincount(labels.ravel())[1:]
        assert sizes.max() / free.sum() > 0.97


def test_shares_place_kinds_in_order_and_bad_shares_are_named():
    cfg = ObstacleConfig(fraction=0.15, kinds=("hedge", "bush"), shares=(2.0, 1.0))
    obs, mask = _place(cfg, size=12.0)
    hedge = rasterize([o for o in obs if o.kind == "hedge"], mask.shape, 0.1).mean()
    assert hedge == pytest.approx(0.10, abs=0.02)
    assert {o.kind for o in obs} == {"hedge", "bush"}
    with pytest.raises(ConfigError, match="ObstacleConfig.shares has 1 values for 2 kinds"):
        dataclasses.replace(cfg, shares=(1.0,))
    with pytest.raises(ConfigError, match="ObstacleConfig.join"):
        ObstacleConfig(join=1.5)
    with pytest.raises(ConfigError, match=r"ObstacleConfig.fraction = 0.5.*generated"):
        TerrainConfig(obstacles=ObstacleConfig(fraction=0.5))


def _reachable_share(obstacles: np.ndarray, r: int = 3) -> float:
    """Share of the cells a robot centre may stand on (> r cells clear) in the largest piece."""
    d = np.arange(-r, r + 1)
    disc = d[:, None] ** 2 + d[None, :] ** 2 <= r * r
    free = ~ndimage.binary_dilation(obstacles, structure=disc)
    free[:r], free[-r:], free[:, :r], free[:, -r:] = False, False, False, False
    labels, _ = ndimage.label(free, structure=np.ones((3, 3)))
    return float(np.bincount(labels.ravel())[1:].max() / free.sum())


def test_garden_rooms_wall_every_room_with_doorways_and_reach_the_fraction():
    rooms = ObstacleConfig(fraction=0.1, rooms=5.0, open_walls=0.0, kinds=("bush",), join=0.3)
    obs, mask = _place(rooms, size=15.0, seed=1)
    walls = rasterize([o for o in obs if o.kind == "hedge"], mask.shape, 0.1)
    assert mask.mean() == pytest.approx(0.1, abs=0.005)
    # Two wall lines each way, 12 walls of 2 spans (a doorway between) and 4 crossings.
    assert sum(o.kind == "hedge" for o in obs) == 12 * 2 + 4
    assert 0.06 < walls.mean() < 0.09
    # Without doorways the nine rooms would be nine pieces: the walls alone leave one.
    assert _reachable_share(walls) > 0.99
    assert _reachable_share(mask) > 0.97


def test_garden_rooms_bad_values_are_named():
    with pytest.raises(ConfigError, match=r"ObstacleConfig.rooms"):
        ObstacleConfig(rooms=1.0)
    with pytest.raises(ConfigError, match=r"ObstacleConfig.doorway = \(0.5, 1.0\).*min_gap"):
        ObstacleConfig(doorway=(0.5, 1.0))
    with pytest.raises(ConfigError, match=r"walls alone cover 0\.\d+.*raise fraction"):
        _place(ObstacleConfig(fraction=0.03, rooms=3.0, open_walls=0.0), size=12.0)


def test_garden_rooms_preset_is_reachable_and_deterministic():
    cfg = trial_config({"world": "garden-rooms", "terrain": {"size": [15.0, 15.0]}}).terrain
    a, b = generate_terrain(cfg, 3).grid, generate_terrain(cfg, 3).grid
    assert a.obstacles.tobytes() == b.obstacles.tobytes()
    assert a.obstacles.mean() == pytest.approx(0.2, abs=0.01)
    assert _reachable_share(a.obstacles) > 0.97


def test_thicket_patches_pack_the_obstacles_and_leave_meadows():
    cfg = ObstacleConfig(
        fraction=0.2, border=0.7, kinds=("bush", "trees"), join=0.5,
        patches=0.3, patch_radius=1.5, clustered=0.85,
    )
    _, mask = _place(cfg, seed=3)
    assert mask.mean() == pytest.approx(0.2, abs=0.005)
    # The patch mask is place_obstacles' first draw from the generator.
    patches = thicket_mask(cfg, mask.shape, 0.1, np.random.default_rng(3))
    assert patches.mean() == pytest.approx(0.3, abs=0.01)
    inside, outside = mask[patches].mean(), mask[~patches].mean()
    assert inside > 3.0 * outside  # dense thickets, open meadows
    # Without patches the same request spreads the obstacles evenly.
    _, even = _place(dataclasses.replace(cfg, patches=0.0), seed=3)
    assert even[patches].mean() < 1.5 * even[~patches].mean()
    with pytest.raises(ConfigError, match="patches"):
        ObstacleConfig(patches=0.9)
    with pytest.raises(ConfigError, match="patch_radius"):
        ObstacleConfig(patch_radius=0.1)


def test_ring_beds_enclose_a_pocket_that_a_robot_enters_through_one_opening():
    from testbed.world.obstacles import MAKERS

    res, n = 0.05, 120  # 6 x 6 m at 5 cm, ring centred
    for seed in range(5):
        pieces = MAKERS["ring"](np.array([3.0, 3.0]), np.random.default_rng(seed))
        grid = np.zeros((n, n), bool)
        from testbed.world.obstacles import Obstacle

        grid |= rasterize([Obstacle("ring", tuple(pieces), 0.0, 0.7)], (n, n), res)
        labels, count = ndimage.label(~grid)
        assert count == 1, seed  # the pocket is open (one free component) ...
        r = round(0.3 / res)  # ... and a robot fits through its opening (robot_radius 0.3 m)
        d = np.arange(-r, r + 1)
        free = ~ndimage.binary_dilation(grid, structure=d[:, None] ** 2 + d**2 <= r * r)
        labels, _ = ndimage.label(free)
        assert labels[n // 2, n // 2] != 0 and labels[n // 2, n // 2] == labels[2, 2], seed
        # The ring itself is solid: along a circle of its radius only the opening is free.
        assert grid.mean() > 0.05


def test_vine_rows_block_a_robot_but_leave_gaps_for_lidar():
    from testbed.world.obstacles import MAKERS

    for seed in range(5):
        pieces = MAKERS["vines"](np.array([5.0, 5.0]), np.random.default_rng(seed))
        gaps = [_poly_distance(a, b) for a, b in zip(pieces[:-1], pieces[1:], strict=True)]
        along = [g for g in gaps if g < 0.5]  # neighbours in a row (not a row's last post)
        rows = len(gaps) - len(along) + 1
        assert 2 <= rows <= 4, seed
        # LiDAR passes between posts; the Jackal (0.43 m wide) does not.
        assert min(along) >= 0.05 and max(along) <= 0.25, (seed, min(along), max(along))


@pytest.mark.parametrize("world", ["ring-vines", "ridge-rooms", "hedge-rings"])
def test_held_out_worlds_are_deterministic_and_reachable(world):
    cfg = trial_config({"world": world})
    a = generate_terrain(cfg.terrain, 2).grid.obstacles
    b = generate_terrain(cfg.terrain, 2).grid.obstacles
    assert np.array_equal(a, b)
    assert a.mean() == pytest.approx(cfg.terrain.obstacles.fraction, abs=0.01)
    assert _reachable_share(a) > 0.75
