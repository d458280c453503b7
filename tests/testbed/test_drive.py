import numpy as np
import pytest

from testbed.world.jackal import MAX_WHEEL_SPEED, Jackal
from testbed.world.physics import World

from .helpers import hand_terrain, hill


def test_half_metre_per_second_for_4s_moves_2m_on_flat_ground():
    w = World(hand_terrain(), [(3.0, 5.0, 0.0)])
    p0 = w.pose(0)
    w.set_command(0, 0.5, 0.0)
    w.step(2000)
    p1 = w.pose(0)
    assert np.linalg.norm(p1[:2] - p0[:2]) == pytest.approx(2.0, abs=0.15)
    assert abs(p1[1] - p0[1]) < 0.05  # straight


def test_yaw_rate_tracks_command_on_flat_ground():
    # DriveConfig.track_scale is calibrated so a commanded 1 rad/s turns at about 1 rad/s.
    w = World(hand_terrain(), [(5.0, 5.0, 0.0)])
    w.set_command(0, 0.0, 1.0)
    w.step(500)
    y0 = w.pose(0)[3]
    w.step(500)
    turned = np.unwrap([y0, w.pose(0)[3]])[1] - y0
    assert turned == pytest.approx(1.0, abs=0.15)


def test_climbs_a_0_3m_hill():
    t = hand_terrain(heights=hill(centre=(5.0, 5.0), height=0.3, sigma=1.0))
    w = World(t, [(2.0, 5.0, 0.0)])
    w.set_command(0, 0.5, 0.0)
    top = 0.0
    for _ in range(20):
        w.step(250)
        top = max(top, w.pose(0)[2])
    # The axle reaches the summit: 0.3 m terrain + 0.098 m wheel radius (less a little slip).
    assert top > 0.3 + 0.098 - 0.03
    assert w.pose(0)[0] > 6.0  # went over it, not stuck on the slope


def test_wheel_targets_follow_differential_drive_and_clip():
    j = Jackal("robot0")
    t = j.wheel_targets(0.5, 0.0)
    np.testing.assert_allclose(t, 0.5 / 0.098)
    t = j.wheel_targets(0.0, 1.0)
    assert t[0] < 0 < t[1] and t[0] == pytest.approx(-t[1]) and t[2] == t[0]
    t = j.wheel_targets(5.0, 3.0)
    assert np.abs(t).max() == pytest.approx(MAX_WHEEL_SPEED)
