import numpy as np
import pytest
from scipy import stats

from testbed.core.config import ConfigError
from testbed.core.maps import GridMap
from testbed.world.comms import Comms, CommsConfig, rasterize_points, thin
from testbed.world.energy import EnergyConfig, EnergyMeter
from testbed.world.physics import tilt_of
from testbed.world.sim import SimConfig, TeamSim

from .helpers import hand_terrain, hill


def test_energy_matches_hand_computation():
    m = EnergyMeter(EnergyConfig(w=1.0, k=2.0), budget=10.0, start_xyz=[0, 0, 0])
    # 3-4-5 move climbing 0.5 m, then 1 m flat, then 2 m descending 0.3 m.
    assert m.update([3, 4, 0.5]) == pytest.approx(5 + 2 * 0.5)
    assert m.update([4, 4, 0.5]) == pytest.approx(1.0)
    assert m.update([4, 6, 0.2]) == pytest.approx(2.0)  # descending is free
    assert m.used == pytest.approx(9.0)
    assert m.distance == pytest.approx(8.0) and m.climbed == pytest.approx(0.5)
    assert m.left == pytest.approx(1.0) and not m.exhausted
    m.update([5, 6, 0.2])
    assert m.exhausted and m.left == 0.0


def test_energy_in_simulation_counts_the_climb_and_stops_the_robot():
    t = hand_terrain(heights=hill(centre=(5.0, 5.0), height=0.3, sigma=1.0))
    sim = TeamSim(t, [(2.0, 5.0, 0.0)], SimConfig(), budgets=[2.5], seed=0)
    for _ in range(80):
        sim.tick(np.array([[0.5, 0.0]]))
    e = sim.energy[0]
    assert e.exhausted
    assert e.used == pytest.approx(e.distance + 2.0 * e.climbed)
    # Going straight up the hill, the climb is the terrain's rise between start and stop.
    x_stop = sim.poses()[0, 0]
    rise = t.grid.height_at(np.array([x_stop, 5.0])) - t.grid.height_at(np.array([2.0, 5.0]))
    assert e.climbed == pytest.approx(rise, abs=0.02) and e.climbed > 0.1
    for _ in range(10):
        sim.tick(np.array([[0.5, 0.0]]))
    assert abs(sim.poses()[0, 0] - x_stop) < 0.05  # a spent robot no longer drives
    assert e.used < 2.5 + 0.2  # overshoot bounded by one control period


def test_csp_keeps_a_binomial_fraction():
    rng = np.random.default_rng(0)
    pts = np.zeros((4000, 2))
    for q in (0.25, 0.5, 1.0):
        kept = len(thin(pts, q, rng))
        lo, hi = stats.binom.interval(0.999, 4000, q)
        assert lo <= kept <= hi


def test_exchange_only_in_range_each_point_drawn_once():
    g = GridMap(np.zeros((50, 50), np.float32), np.zeros((50, 50), bool), 0.1)
    c = Comms(CommsConfig(range=1.5, csp=0.5), g, 3, [np.random.default_rng(i) for i in range(3)])
    for k in range(20):
        c.record(0, [1.0 + 0.1 * k, 1.0])
    c.record(1, [3.0, 1.5])
    c.record(2, [4.9, 4.9])
    pos = np.array([[2.9, 1.0], [3.0, 1.5], [4.9, 4.9]])
    assert c.exchange(pos) == 2  # 0 <-> 1 only; robot 2 is out of range
    assert c.images[2].sum() == 0
    first = c.images[1].copy()
    assert 0 < first.sum() < 20
    c.exchange(pos)
    np.testing.assert_array_equal(c.images[1], first)  # dropped points stay dropped
    assert c.exchanges.tolist() == [1, 1, 0]


def test_rasterised_points_land_in_their_cells():
    g = GridMap(np.zeros((20, 30), np.float32), np.zeros((20, 30), bool), 0.1, origin=(1.0, 2.0))
    img = rasterize_points(np.array([[1.05, 2.05], [3.99, 3.99], [9.0, 9.0]]), g)
    assert img[0, 0] == 1 and img[19, 29] == 1 and img.sum() == 2


def test_comms_config_rejects_bad_csp():
    with pytest.raises(ConfigError, match="CommsConfig.csp"):
        CommsConfig(csp=1.5)


def test_parallel_and_overlapped_sensing_give_the_same_maps_as_sequential():
    from testbed.world.lidar import LidarConfig
    from testbed.world.mapping import MappingConfig
    from testbed.world.physics import WorldConfig

    t = hand_terrain(heights=hill(height=0.2))
    starts = [(3.0, 3.0, 0.0), (7.0, 3.0, 2.0), (5.0, 7.0, -1.0)]
    out = []
    for threads, overlap in ((1, False), (1, True), (2, True)):
        cfg = SimConfig(
            sensing_threads=threads,
            overlap_mapping=overlap,
            mapping=MappingConfig(height_noise=0.01),
            world=WorldConfig(lidar=LidarConfig(range_noise=0.01)),
        )
        sim = TeamSim(t, starts, cfg, [1e9] * 3, seed=4)
        for _ in range(15):
            sim.tick(np.array([[0.5, 0.3], [0.4, -0.2], [0.6, 0.1]]))
        out.append(
            (
                sim.poses(),
                [m.heights.copy() for m in sim.maps],
                [m.observed.copy() for m in sim.maps],
            )
        )
        sim.close()
    for other in out[1:]:
        np.testing.assert_array_equal(out[0][0], other[0])
        for a, b in zip(out[0][1] + out[0][2], other[1] + other[2], strict=True):
            np.testing.assert_array_equal(a, b)
    assert out[0][2][0].sum() > 100  # the maps did grow


def test_a_robot_that_rolls_over_is_stopped_and_its_map_frozen():
    # Seen in a 30 m trial: a front wheel climbed a bush and the robot rolled onto its back,
    # then drove on upside down, mapping from a LiDAR under the ground, until it gave up.
    t = hand_terrain()
    sim = TeamSim(t, [(3.0, 5.0, 0.0), (7.0, 5.0, 0.0)], SimConfig(), [20.0, 20.0], seed=0)
    for _ in range(3):
        sim.tick(np.array([[0.5, 0.0], [0.5, 0.0]]))
    assert sim.world.tilt(0) < 0.1 and not sim.tipped.any()
    root = sim.world._root[0]
    x, y, z = root.qpos[:3]
    root.qpos = np.array([x, y, z + 0.2, 0.0, 1.0, 0.0, 0.0])  # on its back (pi about x)
    sim.tick(np.array([[0.5, 0.0], [0.5, 0.0]]))
    assert sim.world.tilt(0) > 3.0
    assert sim.tipped.tolist() == [True, False]
    assert sim.tipped_at[0] == pytest.approx(sim.time)
    assert sim.energy[0].exhausted and not sim.energy[1].exhausted
    seen = sim.maps[0].observed.copy()
    for _ in range(5):
        sim.tick(np.array([[0.5, 0.0], [0.5, 0.0]]))
    np.testing.assert_array_equal(sim.maps[0].observed, seen)  # no more scans integrated
    assert not sim.active()[0]
    with pytest.raises(ConfigError, match="tip_angle"):
        SimConfig(tip_angle=0.1)


def test_tilt_of_a_quaternion_is_the_up_axis_angle():
    # The bridge's robot stack judges roll-over from odom with the same function the world
    # uses, so a stack freezes its map exactly when the testbed's mapper does.
    assert tilt_of(np.array([1.0, 0.0, 0.0, 0.0])) == 0.0
    assert tilt_of(np.array([0.0, 1.0, 0.0, 0.0])) == pytest.approx(np.pi)  # on its back
    half = np.sqrt(0.5)
    assert tilt_of(np.array([half, 0.0, half, 0.0])) == pytest.approx(np.pi / 2)  # on its nose
    assert tilt_of(np.array([half, 0.0, 0.0, half])) == pytest.approx(0.0, abs=1e-12)  # yaw only
