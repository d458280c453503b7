import numpy as np
import pytest

from testbed.core.config import ConfigError
from testbed.world.lidar import HIT_OBSTACLE, HIT_ROBOT, LidarConfig
from testbed.world.physics import World, WorldConfig
from testbed.world.sim import SimConfig, TeamSim

from .helpers import box_piece, hand_terrain


def test_range_to_a_box_at_known_distance_within_1cm():
    # Box face at x = 6.0; the LiDAR sits on the axle centre's vertical at x = 5.0.
    t = hand_terrain(pieces=[box_piece(6.0, 4.0, 6.5, 6.0)])
    w = World(t, [(5.0, 5.0, 0.0)])
    f = w.scan(0)
    x = w.pose(0)[0]
    r = f.scan.ranges
    assert r[0] == pytest.approx(6.0 - x, abs=0.01)
    # Beam at angle a hits the plane x = 6 at (6 - x) / cos(a).
    for deg in (10, 20, 30):
        assert r[deg] == pytest.approx((6.0 - x) / np.cos(np.radians(deg)), abs=0.01)
        assert f.hit_kind[deg] == HIT_OBSTACLE


def test_multiray_equals_mjcf_rangefinders_within_1mm():
    t = hand_terrain(pieces=[box_piece(6.0, 4.0, 6.5, 6.0), box_piece(3.8, 3.6, 4.4, 4.1)])
    w = World(
        t,
        [(5.0, 5.0, 0.3), (4.2, 6.0, 1.0)],
        WorldConfig(rangefinder_ring=True, lidar=LidarConfig(range_max=30.0)),
    )
    assert len(w.robots[0].rangefinders) == 360
    w.set_command(0, 0.3, 0.2)
    w.step(200)
    for i in range(2):
        ray = w.scan(i).scan.ranges
        rf = w.rangefinder_ranges(i)
        rf = np.where(rf < 0, np.inf, rf)
        ok = np.isfinite(ray)
        assert ok.sum() > 100
        np.testing.assert_array_equal(ok, np.isfinite(rf))
        np.testing.assert_allclose(ray[ok], rf[ok], atol=1e-3)


def test_no_self_hits_and_out_of_range_is_no_return():
    w = World(hand_terrain(size=10.0), [(5.0, 5.0, 0.0)], WorldConfig(walls=False))
    s = w.scan(0).scan
    assert np.isinf(s.ranges).all()  # alone on flat ground: nothing within 1.5 m
    t = hand_terrain(pieces=[box_piece(7.0, 4.0, 7.5, 6.0)])  # 2 m away: beyond range
    s = World(t, [(5.0, 5.0, 0.0)]).scan(0).scan
    assert np.isinf(s.ranges[0])


def test_robots_see_each_other():
    w = World(hand_terrain(), [(5.0, 5.0, 0.0), (6.0, 5.0, np.pi)])
    f = w.scan(0)
    assert f.hit_kind[0] == HIT_ROBOT
    assert f.scan.ranges[0] == pytest.approx(1.0 - 0.06, abs=0.03)  # to the other's puck


def test_noise_and_beams_are_configurable_and_seeded():
    t = hand_terrain(pieces=[box_piece(6.0, 3.0, 6.5, 7.0)])
    cfg = WorldConfig(lidar=LidarConfig(beams=90, range_noise=0.02, angle_noise=0.01))
    w = World(t, [(5.0, 5.0, 0.0)], cfg)
    a = w.scan(0, np.random.default_rng(1)).scan
    b = w.scan(0, np.random.default_rng(1)).scan
    c = w.scan(0, np.random.default_rng(2)).scan
    assert a.ranges.shape == (90,)
    assert a.angle_increment == pytest.approx(np.radians(4.0))
    np.testing.assert_array_equal(a.ranges, b.ranges)
    assert not np.array_equal(a.ranges[np.isfinite(a.ranges)], c.ranges[np.isfinite(c.ranges)])


def test_laserscan_has_the_ros_fields():
    s = World(hand_terrain(), [(5.0, 5.0, 0.0)]).scan(0).scan
    for name in (
        "angle_min",
        "angle_max",
        "angle_increment",
        "time_increment",
        "scan_time",
        "range_min",
        "range_max",
        "ranges",
        "intensities",
    ):
        assert hasattr(s, name)
    assert s.frame_id == "robot0/lidar" and s.range_max == 1.5 and s.scan_time == 0.0


def test_scan_time_is_the_sim_loops_scan_period():
    # TeamSim scans once per control tick, so ROS scan_time is 1 / control_rate.
    sim = TeamSim(hand_terrain(), [(5.0, 5.0, 0.0)], SimConfig(control_rate=5.0), [1e9], seed=0)
    try:
        assert sim.scans[0].scan.scan_time == pytest.approx(0.2)
        sim.tick(np.zeros((1, 2)))
        assert sim.scans[0].scan.scan_time == pytest.approx(0.2)
        assert sim.scans[0].scan.stamp == pytest.approx(sim.world.cfg.settle_time + 0.2)
    finally:
        sim.close()


def test_rangefinder_ring_follows_the_beam_count_and_is_off_by_default():
    w = World(hand_terrain(), [(5.0, 5.0, 0.0)])
    assert w.model.nsensor == 0 and w.robots[0].rangefinders == ()
    with pytest.raises(ConfigError, match="WorldConfig.rangefinder_ring"):
        w.rangefinder_ranges(0)
    cfg = WorldConfig(rangefinder_ring=True, lidar=LidarConfig(beams=12))
    w = World(hand_terrain(), [(5.0, 5.0, 0.0), (7.0, 5.0, 0.0)], cfg)
    assert w.model.nsensor == 24 and len(w.robots[1].rangefinders) == 12
    rf = w.rangefinder_ranges(0)
    assert rf.shape == (12,)
    assert rf[0] == pytest.approx(2.0 - 0.06, abs=0.03)  # beam 0 meets the other robot's puck
