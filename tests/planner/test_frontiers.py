"""Frontier detection and clustering on synthetic observed masks."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from planner.frontiers import find_frontiers, frontier_labels, frontier_mask, reachable_goal


def square_mask(shape=(20, 20), lo=5, hi=12):
    observed = np.zeros(shape, dtype=bool)
    observed[lo:hi, lo:hi] = True
    return observed


def test_observed_square_gives_its_border_ring_as_one_frontier():
    observed = square_mask()
    obstacles = np.zeros_like(observed)
    frontiers = find_frontiers(observed, obstacles, min_size=5)
    assert len(frontiers) == 1
    ring = np.zeros_like(observed)
    ring[5:12, 5:12] = True
    ring[6:11, 6:11] = False
    got = np.zeros_like(observed)
    got[frontiers[0].cells[:, 0], frontiers[0].cells[:, 1]] = True
    assert (got == ring).all()
    assert frontiers[0].size == 7 * 4 - 4
    assert_allclose(frontiers[0].centroid, (8.0, 8.0))
    goal = frontiers[0].goal
    assert ring[goal]
    # Every ring cell nearest the centre (8, 8) lies 3 cells away on an edge midpoint.
    assert goal in {(5, 8), (11, 8), (8, 5), (8, 11)}


def test_two_separated_regions_give_two_frontiers():
    observed = np.zeros((20, 40), dtype=bool)
    observed[2:8, 2:8] = True
    observed[10:18, 25:35] = True
    frontiers = find_frontiers(observed, np.zeros_like(observed), min_size=5)
    assert len(frontiers) == 2
    assert [f.size for f in frontiers] == [32, 20]  # largest first
    assert frontiers[0].cells[:, 1].min() == 25
    assert frontiers[1].cells[:, 1].max() == 7
    labels = frontier_labels(frontiers, observed.shape)
    assert labels.dtype == np.int32
    assert (labels == 1).sum() == 32 and (labels == 2).sum() == 20
    assert ((labels > 0) == frontier_mask(observed, np.zeros_like(observed))).all()


def test_obstacles_are_never_frontier_and_can_split_a_cluster():
    observed = square_mask()
    obstacles = np.zeros_like(observed)
    obstacles[5, :] = True  # the north edge of the ring is a wall
    obstacles[6:12, 8] = True  # a wall cutting the south part in two
    mask = frontier_mask(observed, obstacles)
    assert not (mask & obstacles).any()
    frontiers = find_frontiers(observed, obstacles, min_size=1)
    for f in frontiers:
        assert not obstacles[f.cells[:, 0], f.cells[:, 1]].any()
    assert sorted(f.size for f in frontiers) == [8, 8]


def test_grid_border_is_not_unobserved_space():
    observed = np.ones((10, 10), dtype=bool)
    assert find_frontiers(observed, np.zeros_like(observed), min_size=1) == []
    observed[:, 7:] = False
    frontiers = find_frontiers(observed, np.zeros_like(observed), min_size=1)
    assert len(frontiers) == 1
    assert (frontiers[0].cells[:, 1] == 6).all() and frontiers[0].size == 10


def test_tiny_clusters_are_dropped():
    observed = np.zeros((30, 30), dtype=bool)
    observed[3:5, 3:5] = True  # ring of 4 cells
    observed[10:20, 10:20] = True  # ring of 36 cells
    all_frontiers = find_frontiers(observed, np.zeros_like(observed), min_size=1)
    assert sorted(f.size for f in all_frontiers) == [4, 36]
    kept = find_frontiers(observed, np.zeros_like(observed), min_size=5)
    assert [f.size for f in kept] == [36]


def test_reachable_goal_falls_back_to_nearest_reachable_member():
    observed = np.zeros((10, 20), dtype=bool)
    observed[:, :10] = True
    (frontier,) = find_frontiers(observed, np.zeros_like(observed), min_size=1)
    assert frontier.goal in {(4, 9), (5, 9)}
    reachable = np.ones_like(observed)
    assert reachable_goal(frontier, reachable) == frontier.goal
    reachable[3:7, 9] = False
    assert reachable_goal(frontier, reachable) in {(2, 9), (7, 9)}
    assert reachable_goal(frontier, np.zeros_like(observed)) is None
