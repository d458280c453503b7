<mujoco model="jackal scene">
  <include file="jackal.xml"/>

  <statistic center="0 0 0.2" extent="1.5"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="120" elevation="-20"/>
  </visual>

  <asset>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.3 0.4 0.3"
             rgb2="0.2 0.3 0.2" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"/>
  </asset>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane"/>
    <!-- A 0.7 m box 1 m ahead, so the LiDAR has something to see in the viewer. -->
    <geom name="target" type="box" size="0.1 0.5 0.35" pos="1.1 0 0.35" contype="2" conaffinity="2" rgba="0.3 0.6 0.3 1"/>
  </worldbody>
</mujoco>
