import mujoco
import numpy as np
import pytest
from dm_control import composer

from testbed.world.jackal import ASSET_DIR, JACKAL_XML, WHEEL_RADIUS, Jackal
from testbed.world.physics import World

from .helpers import hand_terrain


@pytest.mark.parametrize("keyframe", [None, "home"])
def test_scene_steps_1s_without_warnings_and_rests_on_its_wheels(keyframe):
    m = mujoco.MjModel.from_xml_path(str(ASSET_DIR / "scene.xml"))
    d = mujoco.MjData(m)
    if keyframe:
        mujoco.mj_resetDataKeyframe(m, d, m.key(keyframe).id)
    mujoco.mj_step(m, d, nstep=round(1.0 / m.opt.timestep))
    assert d.time == pytest.approx(1.0)
    assert d.warning.number.tolist() == [0] * int(mujoco.mjtWarning.mjNWARNING)
    # The axle centre rests one wheel radius above the floor, the robot where it started.
    assert d.qpos[2] == pytest.approx(WHEEL_RADIUS, abs=2e-3)
    assert np.abs(d.qpos[:2]).max() < 1e-3
    assert d.ncon == 4  # the four wheels, nothing else


def test_robot_file_ships_one_lidar_site_and_no_sensors():
    m = mujoco.MjModel.from_xml_path(str(JACKAL_XML))
    assert m.nsensor == 0 and m.nsite == 1 and m.nu == 4 and m.nexclude == 0


def test_entity_exposes_wheels_and_lidar_site_as_bound_elements():
    w = World(hand_terrain(), [(3.0, 5.0, 0.0), (6.0, 5.0, np.pi / 2)])
    bind = w.physics.bind
    for i, r in enumerate(w.robots):
        assert isinstance(r, composer.Entity) and r.name == f"robot{i}"
        joints = bind(r.wheel_joints)
        assert len(r.wheel_joints) == 4 and len(r.wheel_geoms) == 4
        assert (w.model.jnt_type[joints.element_id] == mujoco.mjtJoint.mjJNT_HINGE).all()
        # Each motor drives its wheel's joint; each collision sphere sits on its wheel's body.
        np.testing.assert_array_equal(bind(r.actuators).trnid[:, 0], joints.element_id)
        np.testing.assert_array_equal(bind(r.wheel_geoms).bodyid, bind(r.wheel_bodies).element_id)
        np.testing.assert_allclose(bind(r.wheel_geoms).size[:, 0], WHEEL_RADIUS)
        # Wheels in the body frame: front +x, left +y, at the published wheelbase and track.
        np.testing.assert_allclose(
            np.abs(bind(r.wheel_bodies).pos[:, :2]), [[0.131, 0.1878]] * 4, atol=1e-9
        )
        # The LiDAR site rides 0.382 m above the axle centre, facing the robot's heading.
        site = bind(r.lidar_site)
        base = bind(r.base)
        np.testing.assert_allclose(site.xpos, base.xpos + base.xmat.reshape(3, 3)[:, 2] * 0.382)
        assert np.arctan2(site.xmat[3], site.xmat[0]) == pytest.approx(w.pose(i)[3], abs=1e-9)
        assert mujoco.mj_id2name(w.model, mujoco.mjtObj.mjOBJ_SITE, site.element_id) == (
            f"robot{i}/lidar"
        )
        # The free joint lives on the attachment frame: it carries the robot's pose.
        np.testing.assert_allclose(bind(r.root_joint).qpos[:3], base.xpos, atol=1e-9)


def test_commands_reach_the_bound_wheel_motors_left_and_right():
    w = World(hand_terrain(), [(5.0, 5.0, 0.0)])
    r = w.robots[0]
    w.set_command(0, 0.0, 1.0)  # turn left: left wheels backwards, right wheels forwards
    ctrl = w.physics.bind(r.actuators).ctrl
    left = w.physics.bind(r.wheel_bodies).pos[:, 1] > 0
    np.testing.assert_array_equal(ctrl, r.wheel_targets(0.0, 1.0))
    assert left.sum() == 2 and (ctrl[left] < 0).all() and (ctrl[~left] > 0).all()


def test_rangefinder_ring_is_generated_only_when_asked():
    assert Jackal("robot0").rangefinders == () and Jackal("robot0").beam_sites == ()
    j = Jackal("robot0", ring_beams=8)
    assert len(j.rangefinders) == 8 and len(j.beam_sites) == 8
    assert [s.site for s in j.rangefinders] == list(j.beam_sites)
    axes = np.array([s.zaxis for s in j.beam_sites])
    a = np.arange(8) * np.pi / 4
    np.testing.assert_allclose(axes, np.column_stack([np.cos(a), np.sin(a), np.zeros(8)]))
    np.testing.assert_allclose([s.pos for s in j.beam_sites], [j.lidar_site.pos] * 8)
    assert j.root_joint is None  # not attached to an arena yet
