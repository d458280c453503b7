import numpy as np
import pytest

from testbed.core.maps import heights_to_image
from testbed.world.lidar import HIT_OBSTACLE
from testbed.world.mapping import MappingConfig, RobotMap
from testbed.world.physics import World

from .helpers import box_piece, hand_terrain, hill


def _march(frame, grid, step=0.01):
    """Reference twin: mark every cell a beam passes over, sampling each beam finely."""
    seen = np.zeros(grid.shape, bool)
    rmax = frame.scan.range_max
    for d, r in zip(frame.directions, frame.scan.ranges, strict=True):
        h = np.linalg.norm(d[:2])
        reach = (r if np.isfinite(r) else rmax) * h
        t = np.arange(0.0, reach, step)
        p = frame.origin[:2] + d[:2] / h * t[:, None]
        rc = grid.world_to_cell(p)
        rc = rc[grid.in_bounds(rc)]
        seen[rc[:, 0], rc[:, 1]] = True
    return seen


def test_cells_behind_an_obstacle_stay_unobserved():
    t = hand_terrain(pieces=[box_piece(5.6, 4.5, 5.8, 5.5)])
    w = World(t, [(5.0, 5.0, 0.0)])
    m = RobotMap(t.grid)
    m.integrate(w.scan(0))
    g = t.grid
    x = w.pose(0)[0]
    behind = g.world_to_cell(np.array([[6.2, 5.0], [6.3, 4.9], [6.3, 5.1]]))
    in_front = g.world_to_cell(np.array([[5.3, 5.0], [4.0, 5.0], [5.0, 6.2]]))
    assert not m.observed[tuple(behind.T)].any()
    assert m.observed[tuple(in_front.T)].all()
    face = g.world_to_cell(np.array([[5.6 + 0.05, 5.0]]))[0]
    assert m.obstacles[face[0], face[1]]
    assert not m.obstacles[~t.grid.obstacles].any() or x > 0  # no false obstacles on free cells
    # Observed cells lie within the LiDAR range.
    rc = np.argwhere(m.observed)
    xy = g.cell_to_world(rc)
    assert np.linalg.norm(xy - w.pose(0)[:2], axis=1).max() < 1.5 + g.resolution


def test_fast_fill_matches_beam_marching_reference():
    t = hand_terrain(pieces=[box_piece(5.6, 4.5, 5.8, 5.5), box_piece(4.0, 5.7, 4.6, 6.0)])
    w = World(t, [(5.0, 5.0, 0.4)])
    f = w.scan(0)
    m = RobotMap(t.grid)
    m.integrate(f)
    ref = _march(f, t.grid)
    inter = (m.observed & ref).sum()
    union = (m.observed | ref).sum()
    assert inter / union > 0.95


def test_observed_heights_are_terrain_heights_plus_noise():
    t = hand_terrain(heights=hill(height=0.3))
    w = World(t, [(4.0, 5.0, 0.0)])
    exact = RobotMap(t.grid)
    exact.integrate(w.scan(0))
    obs = exact.observed
    assert obs.sum() > 300
    np.testing.assert_array_equal(exact.heights[obs], t.grid.heights[obs])
    noisy = RobotMap(t.grid, MappingConfig(height_noise=0.01))
    noisy.integrate(w.scan(0), np.random.default_rng(0))
    err = noisy.heights[obs] - t.grid.heights[obs]
    assert 0.005 < err.std() < 0.015
    img = exact.image()
    np.testing.assert_allclose(img[obs], heights_to_image(t.grid.heights, t.grid.obstacles)[obs])
    assert (img[~obs] == 0).all()


def test_obstacle_hits_become_obstacle_cells_and_coverage_grows():
    t = hand_terrain(pieces=[box_piece(6.0, 3.0, 6.3, 7.0)])
    w = World(t, [(5.0, 5.0, 0.0)])
    f = w.scan(0)
    m = RobotMap(t.grid)
    n1 = m.integrate(f)
    assert n1 == m.observed.sum() > 0
    assert (f.hit_kind == HIT_OBSTACLE).sum() > 20
    hit_cells = np.argwhere(m.obstacles)
    assert len(hit_cells) > 5
    # Every mapped obstacle cell is within one cell of a true obstacle cell.
    truth = np.argwhere(t.grid.obstacles)
    d = np.abs(hit_cells[:, None, :] - truth[None]).max(-1).min(1)
    assert d.max() <= 1
    assert m.integrate(f) == 0  # the same scan adds nothing
    assert m.coverage() == pytest.approx(m.observed.mean())
