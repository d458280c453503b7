"""Energy-optimal grid paths: the scipy fast path against a pure-Python heapq twin."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import ndimage

from testbed.core.grid import (
    GridPath,
    astar,
    costs_from,
    dilate_disc,
    disc_offsets_mask,
    disc_window,
    grid_path,
    inflate_obstacles,
    path_to,
)

MOVES = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc]


def reference_costs(blocked, heights, start, resolution, w=1.0, k=2.0):
    """Return {cell: Eq. 1 energy} from `start` by plain Dijkstra (the slow twin)."""
    rows, cols = blocked.shape
    if blocked[start]:
        return {}
    dist = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > dist[(r, c)]:
            continue
        for dr, dc in MOVES:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols) or blocked[nr, nc]:
                continue
            if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                continue  # no corner cutting
            climb = max(0.0, float(heights[nr, nc]) - float(heights[r, c]))
            nd = d + w * resolution * math.hypot(dr, dc) + k * climb
            if nd < dist.get((nr, nc), math.inf):
                dist[(nr, nc)] = nd
                heapq.heappush(heap, (nd, (nr, nc)))
    return dist


def random_grid(seed, shape=(15, 20), density=0.25):
    rng = np.random.default_rng(seed)
    blocked = rng.random(shape) < density
    heights = ndimage.gaussian_filter(rng.random(shape), 1.5)
    heights = 0.3 * (heights - heights.min()) / (np.ptp(heights) + 1e-12)
    return blocked, heights.astype(np.float32), rng


def assert_valid_path(path: GridPath, blocked, start, goal):
    cells = path.cells
    assert tuple(cells[0]) == tuple(start) and tuple(cells[-1]) == tuple(goal)
    assert not blocked[cells[:, 0], cells[:, 1]].any()
    steps = np.diff(cells, axis=0)
    if steps.size == 0:
        assert tuple(start) == tuple(goal)
        return
    assert np.abs(steps).max() <= 1 and (np.abs(steps).sum(axis=1) > 0).all()
    for (r, c), (dr, dc) in zip(cells[:-1], steps, strict=True):
        if dr and dc:
            assert not blocked[r + dr, c] and not blocked[r, c + dc]


def test_straight_line_on_flat_ground():
    blocked = np.zeros((5, 10), dtype=bool)
    path = astar(blocked, np.zeros((5, 10)), (2, 0), (2, 9), resolution=0.1)
    assert path is not None
    assert_allclose(path.length_m, 0.9)
    assert_allclose(path.cost, 0.9)
    assert path.climb_m == 0.0
    assert_allclose(path.cells, [[2, c] for c in range(10)])


def test_diagonal_on_flat_ground():
    path = astar(np.zeros((10, 10), bool), np.zeros((10, 10)), (0, 0), (9, 9), resolution=0.5)
    assert path is not None
    assert_allclose(path.length_m, 9 * math.sqrt(2) * 0.5)
    assert_allclose(path.cells, [[i, i] for i in range(10)])


def test_detour_around_wall_without_cutting_corners():
    blocked = np.zeros((7, 7), dtype=bool)
    blocked[0:6, 3] = True  # gap only at row 6
    path = astar(blocked, np.zeros((7, 7)), (0, 0), (0, 6), resolution=1.0)
    assert path is not None
    # (0,0)->(6,2): 2 diagonals + 4 straight; through (6,3); (6,4)->(0,6) mirrors it.
    assert_allclose(path.cost, 4 * math.sqrt(2) + 10)
    assert [6, 3] in path.cells.tolist()
    assert_valid_path(path, blocked, (0, 0), (0, 6))


def test_climb_cost_is_directional():
    heights = np.tile(np.arange(6) * 0.1, (1, 1))
    blocked = np.zeros_like(heights, dtype=bool)
    up = astar(blocked, heights, (0, 0), (0, 5), resolution=0.2, distance_cost=1.0, climb_cost=2.0)
    down = astar(blocked, heights, (0, 5), (0, 0), 0.2, 1.0, 2.0)
    assert up is not None and down is not None
    assert_allclose(up.cost, 5 * 0.2 + 2.0 * 0.5)
    assert_allclose(up.climb_m, 0.5)
    assert_allclose(down.cost, 5 * 0.2)
    assert down.climb_m == 0.0


def test_path_avoids_a_hill_when_climbing_costs_more_than_the_detour():
    heights = np.zeros((9, 9))
    heights[1:8, 4] = 0.3  # a ridge with a flat pass at rows 0 and 8
    blocked = np.zeros_like(heights, dtype=bool)
    path = astar(blocked, heights, (4, 0), (4, 8), resolution=0.1, climb_cost=2.0)
    assert path is not None
    assert path.climb_m == 0.0  # pass detour 0.8*sqrt(2) = 1.13 beats 0.8 + 2 * 0.3 = 1.4
    cheap = astar(blocked, heights, (4, 0), (4, 8), resolution=0.1, climb_cost=0.1)
    assert cheap is not None and cheap.climb_m == pytest.approx(0.3)


@pytest.mark.parametrize(
    ("start", "goal"),
    [((0, 0), (4, 4)), ((4, 4), (0, 0)), ((-1, 0), (0, 0)), ((0, 0), (0, 9)), ((0, 0), (2, 2))],
)
def test_none_when_blocked_out_of_bounds_or_enclosed(start, goal):
    blocked = np.zeros((5, 5), dtype=bool)
    blocked[4, 4] = True
    blocked[1:4, 1:4] = True
    blocked[2, 2] = False  # free cell enclosed by a ring
    assert astar(blocked, np.zeros((5, 5)), start, goal, resolution=0.1) is None


def test_start_equals_goal_is_one_cell():
    path = astar(np.zeros((3, 3), bool), np.zeros((3, 3)), (1, 1), (1, 1), 0.1)
    assert path is not None and path.cells.tolist() == [[1, 1]] and path.cost == 0.0


@pytest.mark.parametrize("seed", range(8))
def test_matches_reference_on_random_grids(seed):
    blocked, heights, rng = random_grid(seed)
    free = np.argwhere(~blocked)
    for _ in range(4):
        start, goal = (tuple(int(v) for v in free[i]) for i in rng.choice(len(free), 2))
        ref = reference_costs(blocked, heights, start, 0.1).get(goal)
        path = astar(blocked, heights, start, goal, resolution=0.1)
        if ref is None:
            assert path is None
            continue
        assert path is not None
        assert_allclose(path.cost, ref, rtol=1e-9, atol=1e-12)
        assert_valid_path(path, blocked, start, goal)
        again = grid_path(path.cells, heights, 0.1)
        assert_allclose(again.cost, path.cost)


@pytest.mark.parametrize(("seed", "w", "k"), [(100, 1.0, 2.0), (101, 0.5, 10.0), (102, 2.0, 0.0)])
def test_matches_reference_on_larger_grids_and_other_costs(seed, w, k):
    blocked, heights, rng = random_grid(seed, shape=(40, 45), density=0.3)
    free = np.argwhere(~blocked)
    start = tuple(int(v) for v in free[rng.integers(len(free))])
    ref = reference_costs(blocked, heights, start, 0.25, w=w, k=k)
    for goal in list(ref)[:: max(1, len(ref) // 15)]:
        path = astar(blocked, heights, start, goal, 0.25, distance_cost=w, climb_cost=k)
        assert path is not None
        assert_allclose(path.cost, ref[goal], rtol=1e-9, atol=1e-12)
        assert_valid_path(path, blocked, start, goal)


def test_costs_from_matches_reference_everywhere():
    blocked, heights, _ = random_grid(42, shape=(18, 18), density=0.2)
    start = tuple(int(v) for v in np.argwhere(~blocked)[0])
    cost, pred = costs_from(blocked, heights, start, 0.1, distance_cost=1.5, climb_cost=3.0)
    ref = reference_costs(blocked, heights, start, 0.1, w=1.5, k=3.0)
    expected = np.full(blocked.shape, np.inf)
    for cell, d in ref.items():
        expected[cell] = d
    assert_allclose(cost, expected, rtol=1e-9, atol=1e-12)
    assert (np.isfinite(cost) == (pred >= 0)).all()
    for goal in list(ref)[::7]:
        cells = path_to(pred, goal)
        assert cells is not None
        assert_allclose(grid_path(cells, heights, 0.1, 1.5, 3.0).cost, ref[goal], rtol=1e-9)


def test_costs_from_limit_prunes_and_blocked_start_gives_nothing():
    blocked = np.zeros((1, 20), dtype=bool)
    cost, pred = costs_from(blocked, np.zeros((1, 20)), (0, 0), 1.0, limit=5.5)
    assert np.isfinite(cost[0, :6]).all() and np.isinf(cost[0, 6:]).all()
    assert path_to(pred, (0, 10)) is None
    assert path_to(pred, (0, 5)).shape == (6, 2)
    blocked[0, 0] = True
    cost, pred = costs_from(blocked, np.zeros((1, 20)), (0, 0), 1.0)
    assert np.isinf(cost).all() and (pred == -1).all()


def test_inflate_obstacles_matches_brute_force_disc():
    rng = np.random.default_rng(3)
    obstacles = rng.random((20, 25)) < 0.03
    for radius in (0.0, 1.0, 2.5, 3.2):
        got = inflate_obstacles(obstacles, radius)
        rr, cc = np.mgrid[0:20, 0:25]
        expected = np.zeros_like(obstacles)
        for r, c in np.argwhere(obstacles):
            expected |= (rr - r) ** 2 + (cc - c) ** 2 <= radius**2
        assert (got == expected).all(), radius
    single = np.zeros((11, 11), dtype=bool)
    single[5, 5] = True
    assert inflate_obstacles(single, 2.5).sum() == 21  # 1 + 4 + 4 + 4 + 8 cells within 2.5


@pytest.mark.parametrize("seed", range(4))
def test_dilate_disc_equals_scipy_dilation_for_large_discs(seed):
    # Radii from 4 cells up take the distance-transform path: the result must be the disc
    # dilation cell for cell, at the grid's edges and on the disc's boundary (r**2 integer).
    rng = np.random.default_rng(seed)
    shape = tuple(int(n) for n in rng.integers(5, 70, size=2))
    mask = rng.random(shape) < (0.002, 0.02, 0.2, 0.6)[seed]
    mask[0, -1] = True  # a corner cell: the disc is clipped by two edges
    for radius in (3.9, 4.0, 5.0, math.sqrt(50.0), 12.5, 30.0):
        want = ndimage.binary_dilation(mask, structure=disc_offsets_mask(radius))
        assert (dilate_disc(mask, radius) == want).all(), (shape, radius)
    assert not dilate_disc(np.zeros(shape, dtype=bool), 30.0).any()
    with pytest.raises(ValueError, match="radius_cells = -1.0; give a radius >= 0"):
        dilate_disc(mask, -1.0)


def test_disc_window_clips_to_the_grid():
    window, sub = disc_window((5, 6), (0, 5), 1.5)
    assert window == (slice(0, 2), slice(4, 6))
    assert sub.tolist() == [[True, True], [True, True]]
    window, sub = disc_window((5, 6), (2, 2), 1.0)
    assert sub.sum() == 5 and np.zeros((5, 6))[window].shape == (3, 3)
    _, sub = disc_window((5, 6), (20, 20), 1.0)
    assert sub.size == 0
