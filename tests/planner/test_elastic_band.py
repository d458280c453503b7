"""Elastic-band deformation and the (v, omega) tracking controller."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from planner.config import NavigationConfig
from planner.elastic_band import ElasticBand, repulsion, resample_path, wrap_angle


def corridor_walls(half_width=0.6, x0=-1.0, x1=6.0, step=0.05):
    xs = np.arange(x0, x1 + 1e-9, step)
    return np.concatenate(
        [np.stack([xs, np.full_like(xs, y)], axis=1) for y in (-half_width, half_width)]
    )


def clearance(points, obstacles):
    d = np.hypot(*(points[:, None, :] - obstacles[None, :, :]).transpose(2, 0, 1))
    return d.min(axis=1)


def test_resample_keeps_spacing_endpoints_and_horizon():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    nodes, reaches = resample_path(path, spacing=0.2, horizon=10.0)
    assert reaches
    assert_allclose(nodes[0], [0, 0])
    assert_allclose(nodes[-1], [1, 1])
    assert nodes.shape == (11, 2)
    assert_allclose(np.hypot(*np.diff(nodes, axis=0).T), 0.2, atol=1e-12)
    cut, reaches = resample_path(path, spacing=0.2, horizon=1.5)
    assert not reaches
    assert_allclose(cut[-1], [1.0, 0.5])


def test_band_in_corridor_moves_off_the_wall_it_hugs():
    cfg = NavigationConfig()
    walls = corridor_walls()
    # The global path leaves the robot at the centre line and hugs the south wall at 0.2 m.
    path = np.array([[0.5, -0.4], [5.0, -0.4]])
    band = ElasticBand(cfg).update(path, (0.0, 0.0, 0.0), walls)
    assert_allclose(band[0], [0.0, 0.0])
    assert band.shape[0] >= 10
    assert clearance(band, walls).min() >= 0.3
    assert clearance(path, walls).min() == pytest.approx(0.2)
    # It still goes where the path goes: forward along the corridor.
    assert band[-1, 0] > 2.5


def test_band_endpoint_is_fixed_when_it_is_the_goal():
    cfg = NavigationConfig()
    walls = corridor_walls()
    path = np.array([[0.5, -0.4], [1.5, -0.4]])
    band = ElasticBand(cfg).update(path, (0.0, 0.0, 0.0), walls)
    assert_allclose(band[-1], [1.5, -0.4])
    assert clearance(band[1:-1], walls).min() > 0.2


def test_repulsion_cancels_between_facing_walls_and_ignores_scan_density():
    walls = corridor_walls(half_width=0.4)
    centre = np.array([[2.0, 0.0]])
    assert_allclose(repulsion(centre, walls, 0.6), 0.0, atol=1e-9)
    one_wall_sparse = corridor_walls(half_width=0.4, step=0.1)[:71]
    one_wall_dense = corridor_walls(half_width=0.4, step=0.01)[:701]
    node = np.array([[2.0, -0.2]])
    sparse, dense = repulsion(node, one_wall_sparse, 0.6), repulsion(node, one_wall_dense, 0.6)
    assert sparse[0, 1] > 0 and sparse[0, 0] == pytest.approx(0.0, abs=1e-9)
    assert_allclose(sparse, dense, rtol=0.05, atol=1e-9)
    assert np.hypot(*sparse[0]) <= 0.6 - 0.2


def test_command_respects_limits_for_random_poses():
    cfg = NavigationConfig(max_speed=0.8, max_yaw_rate=1.5)
    eb = ElasticBand(cfg)
    rng = np.random.default_rng(0)
    obstacles = rng.uniform(-3, 3, size=(50, 2))
    band = np.stack([np.linspace(0, 3, 16), np.zeros(16)], axis=1)
    for _ in range(200):
        pose = (*rng.uniform(-2, 2, size=2), rng.uniform(-math.pi, math.pi))
        v, omega = eb.command(pose, band, obstacles)
        assert -0.15 <= v <= 0.8  # reversing only as the slow blocked-ahead back-off
        assert abs(omega) <= 1.5


def test_blocked_ahead_backs_off_turning_away_from_the_blocking_side():
    cfg = NavigationConfig()
    band = np.stack([np.linspace(0, 3, 16), np.zeros(16)], axis=1)
    # An obstacle corner 0.25 m ahead, 0.15 m to the left of the centre line.
    v, omega = ElasticBand(cfg).command((0.0, 0.0, 0.0), band, np.array([[0.25, 0.15]]))
    assert v == pytest.approx(-0.15)
    assert omega < 0  # turns right, away from it
    v, omega = ElasticBand(cfg).command((0.0, 0.0, 0.0), band, np.array([[0.25, -0.15]]))
    assert v < 0 and omega > 0


def test_full_speed_when_aligned_and_clear():
    cfg = NavigationConfig()
    band = np.stack([np.linspace(0, 3, 16), np.zeros(16)], axis=1)
    v, omega = ElasticBand(cfg).command((0.0, 0.0, 0.0), band, np.zeros((0, 2)))
    assert v == pytest.approx(cfg.max_speed)
    assert omega == pytest.approx(0.0)


def test_facing_away_turns_in_place():
    cfg = NavigationConfig()
    band = np.stack([np.linspace(0, 3, 16), np.zeros(16)], axis=1)
    v, omega = ElasticBand(cfg).command((0.0, 0.0, math.pi - 0.1), band, np.zeros((0, 2)))
    assert v < 0.05
    assert abs(omega) == pytest.approx(cfg.max_yaw_rate)
    assert omega < 0  # shortest turn from yaw ~ +pi back to 0 is clockwise


def test_obstacle_just_ahead_stops_and_nearby_one_slows():
    cfg = NavigationConfig()
    eb = ElasticBand(cfg)
    band = np.stack([np.linspace(0, 3, 16), np.zeros(16)], axis=1)
    v_block, _ = eb.command((0.0, 0.0, 0.0), band, np.array([[0.2, 0.05]]))
    assert v_block <= 0.0  # no forward motion into it
    v_slow, _ = eb.command((0.0, 0.0, 0.0), band, np.array([[0.5, 0.0]]))
    # Clearance counts from the front bumper (0.30 m ahead of the centre).
    assert v_slow == pytest.approx(cfg.max_speed * (0.5 - 0.30) / cfg.slowdown_distance)
    v_side, _ = eb.command((0.0, 0.0, 0.0), band, np.array([[0.2, 0.6]]))
    assert v_side == pytest.approx(cfg.max_speed)  # beside the lane, not in it


def test_wrap_angle():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2)
    assert wrap_angle(0.3) == pytest.approx(0.3)


def test_a_point_nearly_touching_the_bumper_blocks_instead_of_creeping():
    # Speed falls with clearance, so a robot 2 cm short of a lane point would creep at
    # millimetres per second until it gave up. Within 3 cm it backs off instead.
    cfg = NavigationConfig()
    band = np.stack([np.linspace(0, 3, 16), np.zeros(16)], axis=1)
    v, omega = ElasticBand(cfg).command((0.0, 0.0, 0.0), band, np.array([[0.32, -0.24]]))
    assert v == pytest.approx(-0.15) and omega > 0
    v, _ = ElasticBand(cfg).command((0.0, 0.0, 0.0), band, np.array([[0.35, -0.24]]))
    assert v == pytest.approx(cfg.max_speed * 0.05 / cfg.slowdown_distance)
