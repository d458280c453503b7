import mujoco
import numpy as np
import pytest

from testbed.core.config import ConfigError
from testbed.world.physics import PhysicsDivergence, World, WorldConfig
from testbed.world.starts import start_poses
from testbed.world.terrain import TerrainConfig, generate_terrain

from .helpers import hand_terrain

CASES = [
    ((15.0, 15.0), 2, 0),
    ((15.0, 15.0), 6, 1),
    ((30.0, 30.0), 4, 2),
    ((45.0, 15.0), 3, 3),
    ((45.0, 15.0), 6, 4),
    ((30.0, 30.0), 2, 5),
]


@pytest.mark.parametrize(("size", "robots", "seed"), CASES)
def test_scene_compiles_and_steps_5s_without_warnings(size, robots, seed):
    t = generate_terrain(TerrainConfig(size=size), seed)
    layout = ("opposite", "center", "random")[seed % 3]
    w = World(t, start_poses(t.grid, robots, layout, np.random.default_rng(seed)))
    assert [r.name for r in w.robots] == [f"robot{i}" for i in range(robots)]
    for i in range(robots):
        w.set_command(i, 0.4, 0.3 * (-1) ** i)
    w.step(2500)  # 5 s at 500 Hz; step() raises on any MuJoCo warning
    assert w.time == pytest.approx(5.0 + w.cfg.settle_time, abs=1e-6)
    assert not w.data.warning.number.any()
    z = np.array([w.pose(i)[2] for i in range(robots)])
    assert np.all(z > 0.05) and np.all(z < 0.6)  # on the ground, not launched


def test_names_are_namespaced_per_robot():
    t = generate_terrain(TerrainConfig(), 0)
    w = World(t, start_poses(t.grid, 3, "opposite", np.random.default_rng(0)))
    for i in range(3):
        for name in ("lidar", "front_left_wheel"):
            full = f"robot{i}/{name}"
            assert (
                mujoco.mj_name2id(
                    w.model,
                    mujoco.mjtObj.mjOBJ_SITE if name == "lidar" else mujoco.mjtObj.mjOBJ_ACTUATOR,
                    full,
                )
                >= 0
            )


def test_hfield_matches_gridmap_within_1mm():
    t = generate_terrain(TerrainConfig(roughness=0.8), seed=11)
    g = t.grid
    w = World(t, start_poses(g, 1, "random", np.random.default_rng(0)), WorldConfig(walls=False))
    rng = np.random.default_rng(2)
    pts = rng.uniform(0.06, 14.94, (3000, 2))
    gid = np.zeros(1, np.int32)
    checked = 0
    for p in pts:
        d = mujoco.mj_ray(
            w.model, w.data, np.array([p[0], p[1], 3.0]), np.array([0, 0, -1.0]), None, 1, -1, gid
        )
        if w._geom_kind[gid[0]] != 1:  # an obstacle or a robot is above this point
            continue
        assert 3.0 - d == pytest.approx(float(g.height_at(p)), abs=1e-3)
        checked += 1
    assert checked > 2000


def test_divergence_is_an_error_not_a_reset():
    t = hand_terrain()
    w = World(t, [(5.0, 5.0, 0.0)])
    w.data.qvel[:] = 1e12  # blow the state up
    with pytest.raises(PhysicsDivergence, match="MuJoCo warning|non-finite"):
        w.step(10)


def test_same_seed_same_poses_after_10s():
    def run():
        t = generate_terrain(TerrainConfig(), 9)
        w = World(t, start_poses(t.grid, 3, "random", np.random.default_rng(9)))
        for k in range(50):
            for i in range(3):
                w.set_command(i, 0.5, np.sin(0.1 * k + i))
            w.step(100)
        return np.array([w.pose(i) for i in range(3)])

    np.testing.assert_array_equal(run(), run())


def test_more_robots_than_free_start_cells_names_the_field():
    t = hand_terrain(size=3.0)
    with pytest.raises(ConfigError, match="robots"):
        start_poses(t.grid, 40, "center", np.random.default_rng(0))
    with pytest.raises(ConfigError, match="layout"):
        start_poses(t.grid, 2, "diagonal", np.random.default_rng(0))


@pytest.mark.parametrize("layout", ["opposite", "center", "random"])
def test_start_layouts_are_free_and_separated(layout):
    t = generate_terrain(TerrainConfig(), 3)
    starts = np.array(start_poses(t.grid, 4, layout, np.random.default_rng(1)))[:, :2]
    d = np.linalg.norm(starts[:, None] - starts[None], axis=-1) + np.eye(4) * 99
    assert d.min() >= (3.0 if layout == "random" else 1.0)
    assert not t.grid.obstacles[tuple(t.grid.world_to_cell(starts).T)].any()
    if layout == "center":
        assert np.linalg.norm(starts - 7.5, axis=1).max() < 2.5
    if layout == "opposite":
        assert np.linalg.norm(starts - 7.5, axis=1).min() > 4.0
