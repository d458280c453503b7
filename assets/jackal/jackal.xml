<!--
  Clearpath Jackal UGV, authored for fourcnet in MuJoCo Menagerie style.
  Robot only: no floor, no light (see scene.xml). Dimensions and their sources: README.md.
  Frame: x forward, y left, z up; the root body's origin is the axle centre.
-->
<mujoco model="jackal">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="jackal">
      <joint damping="0.05" armature="0.01"/>
      <default class="visual">
        <geom type="box" contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <!-- Collision bits: 1 = ground contact (terrain, wheels), 2 = bodies (chassis, mast,
           LiDAR, obstacles, other robots). The chassis never tests against the terrain, which
           keeps narrow-phase cost to the four wheels; the 63 mm ground clearance is kept.
           A wheel never touches its own chassis: MuJoCo filters parent-child contacts. -->
      <default class="collision">
        <geom group="3" friction="1.0 0.02 0.001" condim="3" solref="0.004 1" contype="2"
              conaffinity="2"/>
        <default class="wheel_collision">
          <!-- Group 1, not 3: wheels sit below the beams, and leaving them out of the ray
               casts spares every beam a test against its own robot's four wheels.
               condim 4 (sliding + torsional friction, no rolling friction): condim 6 cost 9 %
               of the physics rate for a rolling resistance of 1 mm; condim 3 (21 % faster)
               made turns less damped and robots grazed obstacles in 2 of 8 test trials. -->
          <geom type="sphere" size="0.098" friction="1.1 0.02 0.001" condim="4" contype="3"
                conaffinity="3" group="1"/>
        </default>
      </default>
      <default class="wheel_visual">
        <geom type="cylinder" size="0.098 0.025" zaxis="0 1 0" contype="0" conaffinity="0"
              group="2" density="0" rgba="0.1 0.1 0.1 1"/>
      </default>
      <default class="wheel_joint">
        <joint type="hinge" axis="0 1 0" damping="0.02" armature="0.01"/>
      </default>
      <default class="wheel_motor">
        <!-- Velocity servo per wheel: 20.4 rad/s = 2.0 m/s top speed at r = 0.098 m. -->
        <velocity kv="6" ctrlrange="-20.4 20.4" forcerange="-12 12"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base_link" childclass="jackal">
      <freejoint name="root"/>
      <!-- Chassis with mast and LiDAR: 15.4 kg of the 17 kg, inertia of a uniform box. -->
      <inertial pos="0 0 0.06" mass="15.4" diaginertia="0.1616 0.2621 0.3406"/>
      <geom name="chassis_visual" class="visual" size="0.21 0.14 0.0935" pos="0 0 0.0585"
            rgba="0.95 0.75 0.05 1"/>
      <geom name="chassis" class="collision" type="box" size="0.21 0.14 0.0935" pos="0 0 0.0585"/>
      <geom name="mast_visual" class="visual" type="cylinder" size="0.03 0.1" pos="0 0 0.252"
            rgba="0.2 0.2 0.2 1"/>
      <geom name="mast" class="collision" type="cylinder" size="0.03 0.1" pos="0 0 0.252"/>
      <!-- A puck LiDAR on the mast: robots see each other's pucks at beam height. Its site
           sits on the root body, so the ray casts exclude the whole chassis in one go; the
           rangefinder ring (testbed.world.jackal.Jackal(ring=...)) is generated in code. -->
      <geom name="lidar_visual" class="visual" type="cylinder" size="0.06 0.035"
            pos="0 0 0.382" rgba="0.15 0.15 0.15 1"/>
      <geom name="lidar_puck" class="collision" type="cylinder" size="0.06 0.035" pos="0 0 0.382"/>
      <site name="lidar" type="cylinder" size="0.005 0.001" pos="0 0 0.382" group="4"/>
      <body name="front_left_wheel" pos="0.131 0.1878 0">
        <inertial pos="0 0 0" mass="0.4" diaginertia="0.0011 0.0019 0.0011"/>
        <joint name="front_left_wheel" class="wheel_joint"/>
        <geom class="wheel_visual"/>
        <geom name="front_left_wheel" class="wheel_collision"/>
      </body>
      <body name="front_right_wheel" pos="0.131 -0.1878 0">
        <inertial pos="0 0 0" mass="0.4" diaginertia="0.0011 0.0019 0.0011"/>
        <joint name="front_right_wheel" class="wheel_joint"/>
        <geom class="wheel_visual"/>
        <geom name="front_right_wheel" class="wheel_collision"/>
      </body>
      <body name="rear_left_wheel" pos="-0.131 0.1878 0">
        <inertial pos="0 0 0" mass="0.4" diaginertia="0.0011 0.0019 0.0011"/>
        <joint name="rear_left_wheel" class="wheel_joint"/>
        <geom class="wheel_visual"/>
        <geom name="rear_left_wheel" class="wheel_collision"/>
      </body>
      <body name="rear_right_wheel" pos="-0.131 -0.1878 0">
        <inertial pos="0 0 0" mass="0.4" diaginertia="0.0011 0.0019 0.0011"/>
        <joint name="rear_right_wheel" class="wheel_joint"/>
        <geom class="wheel_visual"/>
        <geom name="rear_right_wheel" class="wheel_collision"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="front_left_wheel" class="wheel_motor" joint="front_left_wheel"/>
    <velocity name="front_right_wheel" class="wheel_motor" joint="front_right_wheel"/>
    <velocity name="rear_left_wheel" class="wheel_motor" joint="rear_left_wheel"/>
    <velocity name="rear_right_wheel" class="wheel_motor" joint="rear_right_wheel"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0 0.1 1 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
