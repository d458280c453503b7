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
           keeps narrow-phase cost to the four wheels; the 63 mm ground clearance is kept. -->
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
      <default class="beam">
        <site type="sphere" size="0.002" pos="0 0 0.382" group="4" rgba="1 0.2 0.2 0.5"/>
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
      <!-- A puck LiDAR on the mast: robots see each other's pucks at beam height. Its sites
           sit on the root body, so the ray casts exclude the whole chassis in one go. -->
      <geom name="lidar_visual" class="visual" type="cylinder" size="0.06 0.035"
            pos="0 0 0.382" rgba="0.15 0.15 0.15 1"/>
      <geom name="lidar_puck" class="collision" type="cylinder" size="0.06 0.035" pos="0 0 0.382"/>
      <site name="lidar" type="cylinder" size="0.005 0.001" pos="0 0 0.382" group="4"/>
      <!-- lidar sites begin -->
      <site name="beam000" class="beam" zaxis="1.000000 0.000000 0"/>
      <site name="beam001" class="beam" zaxis="0.999848 0.017452 0"/>
      <site name="beam002" class="beam" zaxis="0.999391 0.034899 0"/>
      <site name="beam003" class="beam" zaxis="0.998630 0.052336 0"/>
      <site name="beam004" class="beam" zaxis="0.997564 0.069756 0"/>
      <site name="beam005" class="beam" zaxis="0.996195 0.087156 0"/>
      <site name="beam006" class="beam" zaxis="0.994522 0.104528 0"/>
      <site name="beam007" class="beam" zaxis="0.992546 0.121869 0"/>
      <site name="beam008" class="beam" zaxis="0.990268 0.139173 0"/>
      <site name="beam009" class="beam" zaxis="0.987688 0.156434 0"/>
      <site name="beam010" class="beam" zaxis="0.984808 0.173648 0"/>
      <site name="beam011" class="beam" zaxis="0.981627 0.190809 0"/>
      <site name="beam012" class="beam" zaxis="0.978148 0.207912 0"/>
      <site name="beam013" class="beam" zaxis="0.974370 0.224951 0"/>
      <site name="beam014" class="beam" zaxis="0.970296 0.241922 0"/>
      <site name="beam015" class="beam" zaxis="0.965926 0.258819 0"/>
      <site name="beam016" class="beam" zaxis="0.961262 0.275637 0"/>
      <site name="beam017" class="beam" zaxis="0.956305 0.292372 0"/>
      <site name="beam018" class="beam" zaxis="0.951057 0.309017 0"/>
      <site name="beam019" class="beam" zaxis="0.945519 0.325568 0"/>
      <site name="beam020" class="beam" zaxis="0.939693 0.342020 0"/>
      <site name="beam021" class="beam" zaxis="0.933580 0.358368 0"/>
      <site name="beam022" class="beam" zaxis="0.927184 0.374607 0"/>
      <site name="beam023" class="beam" zaxis="0.920505 0.390731 0"/>
      <site name="beam024" class="beam" zaxis="0.913545 0.406737 0"/>
      <site name="beam025" class="beam" zaxis="0.906308 0.422618 0"/>
      <site name="beam026" class="beam" zaxis="0.898794 0.438371 0"/>
      <site name="beam027" class="beam" zaxis="0.891007 0.453990 0"/>
      <site name="beam028" class="beam" zaxis="0.882948 0.469472 0"/>
      <site name="beam029" class="beam" zaxis="0.874620 0.484810 0"/>
      <site name="beam030" class="beam" zaxis="0.866025 0.500000 0"/>
      <site name="beam031" class="beam" zaxis="0.857167 0.515038 0"/>
      <site name="beam032" class="beam" zaxis="0.848048 0.529919 0"/>
      <site name="beam033" class="beam" zaxis="0.838671 0.544639 0"/>
      <site name="beam034" class="beam" zaxis="0.829038 0.559193 0"/>
      <site name="beam035" class="beam" zaxis="0.819152 0.573576 0"/>
      <site name="beam036" class="beam" zaxis="0.809017 0.587785 0"/>
      <site name="beam037" class="beam" zaxis="0.798636 0.601815 0"/>
      <site name="beam038" class="beam" zaxis="0.788011 0.615661 0"/>
      <site name="beam039" class="beam" zaxis="0.777146 0.629320 0"/>
      <site name="beam040" class="beam" zaxis="0.766044 0.642788 0"/>
      <site name="beam041" class="beam" zaxis="0.754710 0.656059 0"/>
      <site name="beam042" class="beam" zaxis="0.743145 0.669131 0"/>
      <site name="beam043" class="beam" zaxis="0.731354 0.681998 0"/>
      <site name="beam044" class="beam" zaxis="0.719340 0.694658 0"/>
      <site name="beam045" class="beam" zaxis="0.707107 0.707107 0"/>
      <site name="beam046" class="beam" zaxis="0.694658 0.719340 0"/>
      <site name="beam047" class="beam" zaxis="0.681998 0.731354 0"/>
      <site name="beam048" class="beam" zaxis="0.669131 0.743145 0"/>
      <site name="beam049" class="beam" zaxis="0.656059 0.754710 0"/>
      <site name="beam050" class="beam" zaxis="0.642788 0.766044 0"/>
      <site name="beam051" class="beam" zaxis="0.629320 0.777146 0"/>
      <site name="beam052" class="beam" zaxis="0.615661 0.788011 0"/>
      <site name="beam053" class="beam" zaxis="0.601815 0.798636 0"/>
      <site name="beam054" class="beam" zaxis="0.587785 0.809017 0"/>
      <site name="beam055" class="beam" zaxis="0.573576 0.819152 0"/>
      <site name="beam056" class="beam" zaxis="0.559193 0.829038 0"/>
      <site name="beam057" class="beam" zaxis="0.544639 0.838671 0"/>
      <site name="beam058" class="beam" zaxis="0.529919 0.848048 0"/>
      <site name="beam059" class="beam" zaxis="0.515038 0.857167 0"/>
      <site name="beam060" class="beam" zaxis="0.500000 0.866025 0"/>
      <site name="beam061" class="beam" zaxis="0.484810 0.874620 0"/>
      <site name="beam062" class="beam" zaxis="0.469472 0.882948 0"/>
      <site name="beam063" class="beam" zaxis="0.453990 0.891007 0"/>
      <site name="beam064" class="beam" zaxis="0.438371 0.898794 0"/>
      <site name="beam065" class="beam" zaxis="0.422618 0.906308 0"/>
      <site name="beam066" class="beam" zaxis="0.406737 0.913545 0"/>
      <site name="beam067" class="beam" zaxis="0.390731 0.920505 0"/>
      <site name="beam068" class="beam" zaxis="0.374607 0.927184 0"/>
      <site name="beam069" class="beam" zaxis="0.358368 0.933580 0"/>
      <site name="beam070" class="beam" zaxis="0.342020 0.939693 0"/>
      <site name="beam071" class="beam" zaxis="0.325568 0.945519 0"/>
      <site name="beam072" class="beam" zaxis="0.309017 0.951057 0"/>
      <site name="beam073" class="beam" zaxis="0.292372 0.956305 0"/>
      <site name="beam074" class="beam" zaxis="0.275637 0.961262 0"/>
      <site name="beam075" class="beam" zaxis="0.258819 0.965926 0"/>
      <site name="beam076" class="beam" zaxis="0.241922 0.970296 0"/>
      <site name="beam077" class="beam" zaxis="0.224951 0.974370 0"/>
      <site name="beam078" class="beam" zaxis="0.207912 0.978148 0"/>
      <site name="beam079" class="beam" zaxis="0.190809 0.981627 0"/>
      <site name="beam080" class="beam" zaxis="0.173648 0.984808 0"/>
      <site name="beam081" class="beam" zaxis="0.156434 0.987688 0"/>
      <site name="beam082" class="beam" zaxis="0.139173 0.990268 0"/>
      <site name="beam083" class="beam" zaxis="0.121869 0.992546 0"/>
      <site name="beam084" class="beam" zaxis="0.104528 0.994522 0"/>
      <site name="beam085" class="beam" zaxis="0.087156 0.996195 0"/>
      <site name="beam086" class="beam" zaxis="0.069756 0.997564 0"/>
      <site name="beam087" class="beam" zaxis="0.052336 0.998630 0"/>
      <site name="beam088" class="beam" zaxis="0.034899 0.999391 0"/>
      <site name="beam089" class="beam" zaxis="0.017452 0.999848 0"/>
      <site name="beam090" class="beam" zaxis="0.000000 1.000000 0"/>
      <site name="beam091" class="beam" zaxis="-0.017452 0.999848 0"/>
      <site name="beam092" class="beam" zaxis="-0.034899 0.999391 0"/>
      <site name="beam093" class="beam" zaxis="-0.052336 0.998630 0"/>
      <site name="beam094" class="beam" zaxis="-0.069756 0.997564 0"/>
      <site name="beam095" class="beam" zaxis="-0.087156 0.996195 0"/>
      <site name="beam096" class="beam" zaxis="-0.104528 0.994522 0"/>
      <site name="beam097" class="beam" zaxis="-0.121869 0.992546 0"/>
      <site name="beam098" class="beam" zaxis="-0.139173 0.990268 0"/>
      <site name="beam099" class="beam" zaxis="-0.156434 0.987688 0"/>
      <site name="beam100" class="beam" zaxis="-0.173648 0.984808 0"/>
      <site name="beam101" class="beam" zaxis="-0.190809 0.981627 0"/>
      <site name="beam102" class="beam" zaxis="-0.207912 0.978148 0"/>
      <site name="beam103" class="beam" zaxis="-0.224951 0.974370 0"/>
      <site name="beam104" class="beam" zaxis="-0.241922 0.970296 0"/>
      <site name="beam105" class="beam" zaxis="-0.258819 0.965926 0"/>
      <site name="beam106" class="beam" zaxis="-0.275637 0.961262 0"/>
      <site name="beam107" class="beam" zaxis="-0.292372 0.956305 0"/>
      <site name="beam108" class="beam" zaxis="-0.309017 0.951057 0"/>
      <site name="beam109" class="beam" zaxis="-0.325568 0.945519 0"/>
      <site name="beam110" class="beam" zaxis="-0.342020 0.939693 0"/>
      <site name="beam111" class="beam" zaxis="-0.358368 0.933580 0"/>
      <site name="beam112" class="beam" zaxis="-0.374607 0.927184 0"/>
      <site name="beam113" class="beam" zaxis="-0.390731 0.920505 0"/>
      <site name="beam114" class="beam" zaxis="-0.406737 0.913545 0"/>
      <site name="beam115" class="beam" zaxis="-0.422618 0.906308 0"/>
      <site name="beam116" class="beam" zaxis="-0.438371 0.898794 0"/>
      <site name="beam117" class="beam" zaxis="-0.453990 0.891007 0"/>
      <site name="beam118" class="beam" zaxis="-0.469472 0.882948 0"/>
      <site name="beam119" class="beam" zaxis="-0.484810 0.874620 0"/>
      <site name="beam120" class="beam" zaxis="-0.500000 0.866025 0"/>
      <site name="beam121" class="beam" zaxis="-0.515038 0.857167 0"/>
      <site name="beam122" class="beam" zaxis="-0.529919 0.848048 0"/>
      <site name="beam123" class="beam" zaxis="-0.544639 0.838671 0"/>
      <site name="beam124" class="beam" zaxis="-0.559193 0.829038 0"/>
      <site name="beam125" class="beam" zaxis="-0.573576 0.819152 0"/>
      <site name="beam126" class="beam" zaxis="-0.587785 0.809017 0"/>
      <site name="beam127" class="beam" zaxis="-0.601815 0.798636 0"/>
      <site name="beam128" class="beam" zaxis="-0.615661 0.788011 0"/>
      <site name="beam129" class="beam" zaxis="-0.629320 0.777146 0"/>
      <site name="beam130" class="beam" zaxis="-0.642788 0.766044 0"/>
      <site name="beam131" class="beam" zaxis="-0.656059 0.754710 0"/>
      <site name="beam132" class="beam" zaxis="-0.669131 0.743145 0"/>
      <site name="beam133" class="beam" zaxis="-0.681998 0.731354 0"/>
      <site name="beam134" class="beam" zaxis="-0.694658 0.719340 0"/>
      <site name="beam135" class="beam" zaxis="-0.707107 0.707107 0"/>
      <site name="beam136" class="beam" zaxis="-0.719340 0.694658 0"/>
      <site name="beam137" class="beam" zaxis="-0.731354 0.681998 0"/>
      <site name="beam138" class="beam" zaxis="-0.743145 0.669131 0"/>
      <site name="beam139" class="beam" zaxis="-0.754710 0.656059 0"/>
      <site name="beam140" class="beam" zaxis="-0.766044 0.642788 0"/>
      <site name="beam141" class="beam" zaxis="-0.777146 0.629320 0"/>
      <site name="beam142" class="beam" zaxis="-0.788011 0.615661 0"/>
      <site name="beam143" class="beam" zaxis="-0.798636 0.601815 0"/>
      <site name="beam144" class="beam" zaxis="-0.809017 0.587785 0"/>
      <site name="beam145" class="beam" zaxis="-0.819152 0.573576 0"/>
      <site name="beam146" class="beam" zaxis="-0.829038 0.559193 0"/>
      <site name="beam147" class="beam" zaxis="-0.838671 0.544639 0"/>
      <site name="beam148" class="beam" zaxis="-0.848048 0.529919 0"/>
      <site name="beam149" class="beam" zaxis="-0.857167 0.515038 0"/>
      <site name="beam150" class="beam" zaxis="-0.866025 0.500000 0"/>
      <site name="beam151" class="beam" zaxis="-0.874620 0.484810 0"/>
      <site name="beam152" class="beam" zaxis="-0.882948 0.469472 0"/>
      <site name="beam153" class="beam" zaxis="-0.891007 0.453990 0"/>
      <site name="beam154" class="beam" zaxis="-0.898794 0.438371 0"/>
      <site name="beam155" class="beam" zaxis="-0.906308 0.422618 0"/>
      <site name="beam156" class="beam" zaxis="-0.913545 0.406737 0"/>
      <site name="beam157" class="beam" zaxis="-0.920505 0.390731 0"/>
      <site name="beam158" class="beam" zaxis="-0.927184 0.374607 0"/>
      <site name="beam159" class="beam" zaxis="-0.933580 0.358368 0"/>
      <site name="beam160" class="beam" zaxis="-0.939693 0.342020 0"/>
      <site name="beam161" class="beam" zaxis="-0.945519 0.325568 0"/>
      <site name="beam162" class="beam" zaxis="-0.951057 0.309017 0"/>
      <site name="beam163" class="beam" zaxis="-0.956305 0.292372 0"/>
      <site name="beam164" class="beam" zaxis="-0.961262 0.275637 0"/>
      <site name="beam165" class="beam" zaxis="-0.965926 0.258819 0"/>
      <site name="beam166" class="beam" zaxis="-0.970296 0.241922 0"/>
      <site name="beam167" class="beam" zaxis="-0.974370 0.224951 0"/>
      <site name="beam168" class="beam" zaxis="-0.978148 0.207912 0"/>
      <site name="beam169" class="beam" zaxis="-0.981627 0.190809 0"/>
      <site name="beam170" class="beam" zaxis="-0.984808 0.173648 0"/>
      <site name="beam171" class="beam" zaxis="-0.987688 0.156434 0"/>
      <site name="beam172" class="beam" zaxis="-0.990268 0.139173 0"/>
      <site name="beam173" class="beam" zaxis="-0.992546 0.121869 0"/>
      <site name="beam174" class="beam" zaxis="-0.994522 0.104528 0"/>
      <site name="beam175" class="beam" zaxis="-0.996195 0.087156 0"/>
      <site name="beam176" class="beam" zaxis="-0.997564 0.069756 0"/>
      <site name="beam177" class="beam" zaxis="-0.998630 0.052336 0"/>
      <site name="beam178" class="beam" zaxis="-0.999391 0.034899 0"/>
      <site name="beam179" class="beam" zaxis="-0.999848 0.017452 0"/>
      <site name="beam180" class="beam" zaxis="-1.000000 0.000000 0"/>
      <site name="beam181" class="beam" zaxis="-0.999848 -0.017452 0"/>
      <site name="beam182" class="beam" zaxis="-0.999391 -0.034899 0"/>
      <site name="beam183" class="beam" zaxis="-0.998630 -0.052336 0"/>
      <site name="beam184" class="beam" zaxis="-0.997564 -0.069756 0"/>
      <site name="beam185" class="beam" zaxis="-0.996195 -0.087156 0"/>
      <site name="beam186" class="beam" zaxis="-0.994522 -0.104528 0"/>
      <site name="beam187" class="beam" zaxis="-0.992546 -0.121869 0"/>
      <site name="beam188" class="beam" zaxis="-0.990268 -0.139173 0"/>
      <site name="beam189" class="beam" zaxis="-0.987688 -0.156434 0"/>
      <site name="beam190" class="beam" zaxis="-0.984808 -0.173648 0"/>
      <site name="beam191" class="beam" zaxis="-0.981627 -0.190809 0"/>
      <site name="beam192" class="beam" zaxis="-0.978148 -0.207912 0"/>
      <site name="beam193" class="beam" zaxis="-0.974370 -0.224951 0"/>
      <site name="beam194" class="beam" zaxis="-0.970296 -0.241922 0"/>
      <site name="beam195" class="beam" zaxis="-0.965926 -0.258819 0"/>
      <site name="beam196" class="beam" zaxis="-0.961262 -0.275637 0"/>
      <site name="beam197" class="beam" zaxis="-0.956305 -0.292372 0"/>
      <site name="beam198" class="beam" zaxis="-0.951057 -0.309017 0"/>
      <site name="beam199" class="beam" zaxis="-0.945519 -0.325568 0"/>
      <site name="beam200" class="beam" zaxis="-0.939693 -0.342020 0"/>
      <site name="beam201" class="beam" zaxis="-0.933580 -0.358368 0"/>
      <site name="beam202" class="beam" zaxis="-0.927184 -0.374607 0"/>
      <site name="beam203" class="beam" zaxis="-0.920505 -0.390731 0"/>
      <site name="beam204" class="beam" zaxis="-0.913545 -0.406737 0"/>
      <site name="beam205" class="beam" zaxis="-0.906308 -0.422618 0"/>
      <site name="beam206" class="beam" zaxis="-0.898794 -0.438371 0"/>
      <site name="beam207" class="beam" zaxis="-0.891007 -0.453990 0"/>
      <site name="beam208" class="beam" zaxis="-0.882948 -0.469472 0"/>
      <site name="beam209" class="beam" zaxis="-0.874620 -0.484810 0"/>
      <site name="beam210" class="beam" zaxis="-0.866025 -0.500000 0"/>
      <site name="beam211" class="beam" zaxis="-0.857167 -0.515038 0"/>
      <site name="beam212" class="beam" zaxis="-0.848048 -0.529919 0"/>
      <site name="beam213" class="beam" zaxis="-0.838671 -0.544639 0"/>
      <site name="beam214" class="beam" zaxis="-0.829038 -0.559193 0"/>
      <site name="beam215" class="beam" zaxis="-0.819152 -0.573576 0"/>
      <site name="beam216" class="beam" zaxis="-0.809017 -0.587785 0"/>
      <site name="beam217" class="beam" zaxis="-0.798636 -0.601815 0"/>
      <site name="beam218" class="beam" zaxis="-0.788011 -0.615661 0"/>
      <site name="beam219" class="beam" zaxis="-0.777146 -0.629320 0"/>
      <site name="beam220" class="beam" zaxis="-0.766044 -0.642788 0"/>
      <site name="beam221" class="beam" zaxis="-0.754710 -0.656059 0"/>
      <site name="beam222" class="beam" zaxis="-0.743145 -0.669131 0"/>
      <site name="beam223" class="beam" zaxis="-0.731354 -0.681998 0"/>
      <site name="beam224" class="beam" zaxis="-0.719340 -0.694658 0"/>
      <site name="beam225" class="beam" zaxis="-0.707107 -0.707107 0"/>
      <site name="beam226" class="beam" zaxis="-0.694658 -0.719340 0"/>
      <site name="beam227" class="beam" zaxis="-0.681998 -0.731354 0"/>
      <site name="beam228" class="beam" zaxis="-0.669131 -0.743145 0"/>
      <site name="beam229" class="beam" zaxis="-0.656059 -0.754710 0"/>
      <site name="beam230" class="beam" zaxis="-0.642788 -0.766044 0"/>
      <site name="beam231" class="beam" zaxis="-0.629320 -0.777146 0"/>
      <site name="beam232" class="beam" zaxis="-0.615661 -0.788011 0"/>
      <site name="beam233" class="beam" zaxis="-0.601815 -0.798636 0"/>
      <site name="beam234" class="beam" zaxis="-0.587785 -0.809017 0"/>
      <site name="beam235" class="beam" zaxis="-0.573576 -0.819152 0"/>
      <site name="beam236" class="beam" zaxis="-0.559193 -0.829038 0"/>
      <site name="beam237" class="beam" zaxis="-0.544639 -0.838671 0"/>
      <site name="beam238" class="beam" zaxis="-0.529919 -0.848048 0"/>
      <site name="beam239" class="beam" zaxis="-0.515038 -0.857167 0"/>
      <site name="beam240" class="beam" zaxis="-0.500000 -0.866025 0"/>
      <site name="beam241" class="beam" zaxis="-0.484810 -0.874620 0"/>
      <site name="beam242" class="beam" zaxis="-0.469472 -0.882948 0"/>
      <site name="beam243" class="beam" zaxis="-0.453990 -0.891007 0"/>
      <site name="beam244" class="beam" zaxis="-0.438371 -0.898794 0"/>
      <site name="beam245" class="beam" zaxis="-0.422618 -0.906308 0"/>
      <site name="beam246" class="beam" zaxis="-0.406737 -0.913545 0"/>
      <site name="beam247" class="beam" zaxis="-0.390731 -0.920505 0"/>
      <site name="beam248" class="beam" zaxis="-0.374607 -0.927184 0"/>
      <site name="beam249" class="beam" zaxis="-0.358368 -0.933580 0"/>
      <site name="beam250" class="beam" zaxis="-0.342020 -0.939693 0"/>
      <site name="beam251" class="beam" zaxis="-0.325568 -0.945519 0"/>
      <site name="beam252" class="beam" zaxis="-0.309017 -0.951057 0"/>
      <site name="beam253" class="beam" zaxis="-0.292372 -0.956305 0"/>
      <site name="beam254" class="beam" zaxis="-0.275637 -0.961262 0"/>
      <site name="beam255" class="beam" zaxis="-0.258819 -0.965926 0"/>
      <site name="beam256" class="beam" zaxis="-0.241922 -0.970296 0"/>
      <site name="beam257" class="beam" zaxis="-0.224951 -0.974370 0"/>
      <site name="beam258" class="beam" zaxis="-0.207912 -0.978148 0"/>
      <site name="beam259" class="beam" zaxis="-0.190809 -0.981627 0"/>
      <site name="beam260" class="beam" zaxis="-0.173648 -0.984808 0"/>
      <site name="beam261" class="beam" zaxis="-0.156434 -0.987688 0"/>
      <site name="beam262" class="beam" zaxis="-0.139173 -0.990268 0"/>
      <site name="beam263" class="beam" zaxis="-0.121869 -0.992546 0"/>
      <site name="beam264" class="beam" zaxis="-0.104528 -0.994522 0"/>
      <site name="beam265" class="beam" zaxis="-0.087156 -0.996195 0"/>
      <site name="beam266" class="beam" zaxis="-0.069756 -0.997564 0"/>
      <site name="beam267" class="beam" zaxis="-0.052336 -0.998630 0"/>
      <site name="beam268" class="beam" zaxis="-0.034899 -0.999391 0"/>
      <site name="beam269" class="beam" zaxis="-0.017452 -0.999848 0"/>
      <site name="beam270" class="beam" zaxis="-0.000000 -1.000000 0"/>
      <site name="beam271" class="beam" zaxis="0.017452 -0.999848 0"/>
      <site name="beam272" class="beam" zaxis="0.034899 -0.999391 0"/>
      <site name="beam273" class="beam" zaxis="0.052336 -0.998630 0"/>
      <site name="beam274" class="beam" zaxis="0.069756 -0.997564 0"/>
      <site name="beam275" class="beam" zaxis="0.087156 -0.996195 0"/>
      <site name="beam276" class="beam" zaxis="0.104528 -0.994522 0"/>
      <site name="beam277" class="beam" zaxis="0.121869 -0.992546 0"/>
      <site name="beam278" class="beam" zaxis="0.139173 -0.990268 0"/>
      <site name="beam279" class="beam" zaxis="0.156434 -0.987688 0"/>
      <site name="beam280" class="beam" zaxis="0.173648 -0.984808 0"/>
      <site name="beam281" class="beam" zaxis="0.190809 -0.981627 0"/>
      <site name="beam282" class="beam" zaxis="0.207912 -0.978148 0"/>
      <site name="beam283" class="beam" zaxis="0.224951 -0.974370 0"/>
      <site name="beam284" class="beam" zaxis="0.241922 -0.970296 0"/>
      <site name="beam285" class="beam" zaxis="0.258819 -0.965926 0"/>
      <site name="beam286" class="beam" zaxis="0.275637 -0.961262 0"/>
      <site name="beam287" class="beam" zaxis="0.292372 -0.956305 0"/>
      <site name="beam288" class="beam" zaxis="0.309017 -0.951057 0"/>
      <site name="beam289" class="beam" zaxis="0.325568 -0.945519 0"/>
      <site name="beam290" class="beam" zaxis="0.342020 -0.939693 0"/>
      <site name="beam291" class="beam" zaxis="0.358368 -0.933580 0"/>
      <site name="beam292" class="beam" zaxis="0.374607 -0.927184 0"/>
      <site name="beam293" class="beam" zaxis="0.390731 -0.920505 0"/>
      <site name="beam294" class="beam" zaxis="0.406737 -0.913545 0"/>
      <site name="beam295" class="beam" zaxis="0.422618 -0.906308 0"/>
      <site name="beam296" class="beam" zaxis="0.438371 -0.898794 0"/>
      <site name="beam297" class="beam" zaxis="0.453990 -0.891007 0"/>
      <site name="beam298" class="beam" zaxis="0.469472 -0.882948 0"/>
      <site name="beam299" class="beam" zaxis="0.484810 -0.874620 0"/>
      <site name="beam300" class="beam" zaxis="0.500000 -0.866025 0"/>
      <site name="beam301" class="beam" zaxis="0.515038 -0.857167 0"/>
      <site name="beam302" class="beam" zaxis="0.529919 -0.848048 0"/>
      <site name="beam303" class="beam" zaxis="0.544639 -0.838671 0"/>
      <site name="beam304" class="beam" zaxis="0.559193 -0.829038 0"/>
      <site name="beam305" class="beam" zaxis="0.573576 -0.819152 0"/>
      <site name="beam306" class="beam" zaxis="0.587785 -0.809017 0"/>
      <site name="beam307" class="beam" zaxis="0.601815 -0.798636 0"/>
      <site name="beam308" class="beam" zaxis="0.615661 -0.788011 0"/>
      <site name="beam309" class="beam" zaxis="0.629320 -0.777146 0"/>
      <site name="beam310" class="beam" zaxis="0.642788 -0.766044 0"/>
      <site name="beam311" class="beam" zaxis="0.656059 -0.754710 0"/>
      <site name="beam312" class="beam" zaxis="0.669131 -0.743145 0"/>
      <site name="beam313" class="beam" zaxis="0.681998 -0.731354 0"/>
      <site name="beam314" class="beam" zaxis="0.694658 -0.719340 0"/>
      <site name="beam315" class="beam" zaxis="0.707107 -0.707107 0"/>
      <site name="beam316" class="beam" zaxis="0.719340 -0.694658 0"/>
      <site name="beam317" class="beam" zaxis="0.731354 -0.681998 0"/>
      <site name="beam318" class="beam" zaxis="0.743145 -0.669131 0"/>
      <site name="beam319" class="beam" zaxis="0.754710 -0.656059 0"/>
      <site name="beam320" class="beam" zaxis="0.766044 -0.642788 0"/>
      <site name="beam321" class="beam" zaxis="0.777146 -0.629320 0"/>
      <site name="beam322" class="beam" zaxis="0.788011 -0.615661 0"/>
      <site name="beam323" class="beam" zaxis="0.798636 -0.601815 0"/>
      <site name="beam324" class="beam" zaxis="0.809017 -0.587785 0"/>
      <site name="beam325" class="beam" zaxis="0.819152 -0.573576 0"/>
      <site name="beam326" class="beam" zaxis="0.829038 -0.559193 0"/>
      <site name="beam327" class="beam" zaxis="0.838671 -0.544639 0"/>
      <site name="beam328" class="beam" zaxis="0.848048 -0.529919 0"/>
      <site name="beam329" class="beam" zaxis="0.857167 -0.515038 0"/>
      <site name="beam330" class="beam" zaxis="0.866025 -0.500000 0"/>
      <site name="beam331" class="beam" zaxis="0.874620 -0.484810 0"/>
      <site name="beam332" class="beam" zaxis="0.882948 -0.469472 0"/>
      <site name="beam333" class="beam" zaxis="0.891007 -0.453990 0"/>
      <site name="beam334" class="beam" zaxis="0.898794 -0.438371 0"/>
      <site name="beam335" class="beam" zaxis="0.906308 -0.422618 0"/>
      <site name="beam336" class="beam" zaxis="0.913545 -0.406737 0"/>
      <site name="beam337" class="beam" zaxis="0.920505 -0.390731 0"/>
      <site name="beam338" class="beam" zaxis="0.927184 -0.374607 0"/>
      <site name="beam339" class="beam" zaxis="0.933580 -0.358368 0"/>
      <site name="beam340" class="beam" zaxis="0.939693 -0.342020 0"/>
      <site name="beam341" class="beam" zaxis="0.945519 -0.325568 0"/>
      <site name="beam342" class="beam" zaxis="0.951057 -0.309017 0"/>
      <site name="beam343" class="beam" zaxis="0.956305 -0.292372 0"/>
      <site name="beam344" class="beam" zaxis="0.961262 -0.275637 0"/>
      <site name="beam345" class="beam" zaxis="0.965926 -0.258819 0"/>
      <site name="beam346" class="beam" zaxis="0.970296 -0.241922 0"/>
      <site name="beam347" class="beam" zaxis="0.974370 -0.224951 0"/>
      <site name="beam348" class="beam" zaxis="0.978148 -0.207912 0"/>
      <site name="beam349" class="beam" zaxis="0.981627 -0.190809 0"/>
      <site name="beam350" class="beam" zaxis="0.984808 -0.173648 0"/>
      <site name="beam351" class="beam" zaxis="0.987688 -0.156434 0"/>
      <site name="beam352" class="beam" zaxis="0.990268 -0.139173 0"/>
      <site name="beam353" class="beam" zaxis="0.992546 -0.121869 0"/>
      <site name="beam354" class="beam" zaxis="0.994522 -0.104528 0"/>
      <site name="beam355" class="beam" zaxis="0.996195 -0.087156 0"/>
      <site name="beam356" class="beam" zaxis="0.997564 -0.069756 0"/>
      <site name="beam357" class="beam" zaxis="0.998630 -0.052336 0"/>
      <site name="beam358" class="beam" zaxis="0.999391 -0.034899 0"/>
      <site name="beam359" class="beam" zaxis="0.999848 -0.017452 0"/>
      <!-- lidar sites end -->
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

  <contact>
    <exclude body1="base_link" body2="front_left_wheel"/>
    <exclude body1="base_link" body2="front_right_wheel"/>
    <exclude body1="base_link" body2="rear_left_wheel"/>
    <exclude body1="base_link" body2="rear_right_wheel"/>
  </contact>

  <actuator>
    <velocity name="front_left_wheel" class="wheel_motor" joint="front_left_wheel"/>
    <velocity name="front_right_wheel" class="wheel_motor" joint="front_right_wheel"/>
    <velocity name="rear_left_wheel" class="wheel_motor" joint="rear_left_wheel"/>
    <velocity name="rear_right_wheel" class="wheel_motor" joint="rear_right_wheel"/>
  </actuator>

  <sensor>
    <framepos name="gps" objtype="site" objname="lidar"/>
    <framequat name="orientation" objtype="site" objname="lidar"/>
    <!-- lidar sensors begin -->
    <rangefinder name="range000" site="beam000" cutoff="30"/>
    <rangefinder name="range001" site="beam001" cutoff="30"/>
    <rangefinder name="range002" site="beam002" cutoff="30"/>
    <rangefinder name="range003" site="beam003" cutoff="30"/>
    <rangefinder name="range004" site="beam004" cutoff="30"/>
    <rangefinder name="range005" site="beam005" cutoff="30"/>
    <rangefinder name="range006" site="beam006" cutoff="30"/>
    <rangefinder name="range007" site="beam007" cutoff="30"/>
    <rangefinder name="range008" site="beam008" cutoff="30"/>
    <rangefinder name="range009" site="beam009" cutoff="30"/>
    <rangefinder name="range010" site="beam010" cutoff="30"/>
    <rangefinder name="range011" site="beam011" cutoff="30"/>
    <rangefinder name="range012" site="beam012" cutoff="30"/>
    <rangefinder name="range013" site="beam013" cutoff="30"/>
    <rangefinder name="range014" site="beam014" cutoff="30"/>
    <rangefinder name="range015" site="beam015" cutoff="30"/>
    <rangefinder name="range016" site="beam016" cutoff="30"/>
    <rangefinder name="range017" site="beam017" cutoff="30"/>
    <rangefinder name="range018" site="beam018" cutoff="30"/>
    <rangefinder name="range019" site="beam019" cutoff="30"/>
    <rangefinder name="range020" site="beam020" cutoff="30"/>
    <rangefinder name="range021" site="beam021" cutoff="30"/>
    <rangefinder name="range022" site="beam022" cutoff="30"/>
    <rangefinder name="range023" site="beam023" cutoff="30"/>
    <rangefinder name="range024" site="beam024" cutoff="30"/>
    <rangefinder name="range025" site="beam025" cutoff="30"/>
    <rangefinder name="range026" site="beam026" cutoff="30"/>
    <rangefinder name="range027" site="beam027" cutoff="30"/>
    <rangefinder name="range028" site="beam028" cutoff="30"/>
    <rangefinder name="range029" site="beam029" cutoff="30"/>
    <rangefinder name="range030" site="beam030" cutoff="30"/>
    <rangefinder name="range031" site="beam031" cutoff="30"/>
    <rangefinder name="range032" site="beam032" cutoff="30"/>
    <rangefinder name="range033" site="beam033" cutoff="30"/>
    <rangefinder name="range034" site="beam034" cutoff="30"/>
    <rangefinder name="range035" site="beam035" cutoff="30"/>
    <rangefinder name="range036" site="beam036" cutoff="30"/>
    <rangefinder name="range037" site="beam037" cutoff="30"/>
    <rangefinder name="range038" site="beam038" cutoff="30"/>
    <rangefinder name="range039" site="beam039" cutoff="30"/>
    <rangefinder name="range040" site="beam040" cutoff="30"/>
    <rangefinder name="range041" site="beam041" cutoff="30"/>
    <rangefinder name="range042" site="beam042" cutoff="30"/>
    <rangefinder name="range043" site="beam043" cutoff="30"/>
    <rangefinder name="range044" site="beam044" cutoff="30"/>
    <rangefinder name="range045" site="beam045" cutoff="30"/>
    <rangefinder name="range046" site="beam046" cutoff="30"/>
    <rangefinder name="range047" site="beam047" cutoff="30"/>
    <rangefinder name="range048" site="beam048" cutoff="30"/>
    <rangefinder name="range049" site="beam049" cutoff="30"/>
    <rangefinder name="range050" site="beam050" cutoff="30"/>
    <rangefinder name="range051" site="beam051" cutoff="30"/>
    <rangefinder name="range052" site="beam052" cutoff="30"/>
    <rangefinder name="range053" site="beam053" cutoff="30"/>
    <rangefinder name="range054" site="beam054" cutoff="30"/>
    <rangefinder name="range055" site="beam055" cutoff="30"/>
    <rangefinder name="range056" site="beam056" cutoff="30"/>
    <rangefinder name="range057" site="beam057" cutoff="30"/>
    <rangefinder name="range058" site="beam058" cutoff="30"/>
    <rangefinder name="range059" site="beam059" cutoff="30"/>
    <rangefinder name="range060" site="beam060" cutoff="30"/>
    <rangefinder name="range061" site="beam061" cutoff="30"/>
    <rangefinder name="range062" site="beam062" cutoff="30"/>
    <rangefinder name="range063" site="beam063" cutoff="30"/>
    <rangefinder name="range064" site="beam064" cutoff="30"/>
    <rangefinder name="range065" site="beam065" cutoff="30"/>
    <rangefinder name="range066" site="beam066" cutoff="30"/>
    <rangefinder name="range067" site="beam067" cutoff="30"/>
    <rangefinder name="range068" site="beam068" cutoff="30"/>
    <rangefinder name="range069" site="beam069" cutoff="30"/>
    <rangefinder name="range070" site="beam070" cutoff="30"/>
    <rangefinder name="range071" site="beam071" cutoff="30"/>
    <rangefinder name="range072" site="beam072" cutoff="30"/>
    <rangefinder name="range073" site="beam073" cutoff="30"/>
    <rangefinder name="range074" site="beam074" cutoff="30"/>
    <rangefinder name="range075" site="beam075" cutoff="30"/>
    <rangefinder name="range076" site="beam076" cutoff="30"/>
    <rangefinder name="range077" site="beam077" cutoff="30"/>
    <rangefinder name="range078" site="beam078" cutoff="30"/>
    <rangefinder name="range079" site="beam079" cutoff="30"/>
    <rangefinder name="range080" site="beam080" cutoff="30"/>
    <rangefinder name="range081" site="beam081" cutoff="30"/>
    <rangefinder name="range082" site="beam082" cutoff="30"/>
    <rangefinder name="range083" site="beam083" cutoff="30"/>
    <rangefinder name="range084" site="beam084" cutoff="30"/>
    <rangefinder name="range085" site="beam085" cutoff="30"/>
    <rangefinder name="range086" site="beam086" cutoff="30"/>
    <rangefinder name="range087" site="beam087" cutoff="30"/>
    <rangefinder name="range088" site="beam088" cutoff="30"/>
    <rangefinder name="range089" site="beam089" cutoff="30"/>
    <rangefinder name="range090" site="beam090" cutoff="30"/>
    <rangefinder name="range091" site="beam091" cutoff="30"/>
    <rangefinder name="range092" site="beam092" cutoff="30"/>
    <rangefinder name="range093" site="beam093" cutoff="30"/>
    <rangefinder name="range094" site="beam094" cutoff="30"/>
    <rangefinder name="range095" site="beam095" cutoff="30"/>
    <rangefinder name="range096" site="beam096" cutoff="30"/>
    <rangefinder name="range097" site="beam097" cutoff="30"/>
    <rangefinder name="range098" site="beam098" cutoff="30"/>
    <rangefinder name="range099" site="beam099" cutoff="30"/>
    <rangefinder name="range100" site="beam100" cutoff="30"/>
    <rangefinder name="range101" site="beam101" cutoff="30"/>
    <rangefinder name="range102" site="beam102" cutoff="30"/>
    <rangefinder name="range103" site="beam103" cutoff="30"/>
    <rangefinder name="range104" site="beam104" cutoff="30"/>
    <rangefinder name="range105" site="beam105" cutoff="30"/>
    <rangefinder name="range106" site="beam106" cutoff="30"/>
    <rangefinder name="range107" site="beam107" cutoff="30"/>
    <rangefinder name="range108" site="beam108" cutoff="30"/>
    <rangefinder name="range109" site="beam109" cutoff="30"/>
    <rangefinder name="range110" site="beam110" cutoff="30"/>
    <rangefinder name="range111" site="beam111" cutoff="30"/>
    <rangefinder name="range112" site="beam112" cutoff="30"/>
    <rangefinder name="range113" site="beam113" cutoff="30"/>
    <rangefinder name="range114" site="beam114" cutoff="30"/>
    <rangefinder name="range115" site="beam115" cutoff="30"/>
    <rangefinder name="range116" site="beam116" cutoff="30"/>
    <rangefinder name="range117" site="beam117" cutoff="30"/>
    <rangefinder name="range118" site="beam118" cutoff="30"/>
    <rangefinder name="range119" site="beam119" cutoff="30"/>
    <rangefinder name="range120" site="beam120" cutoff="30"/>
    <rangefinder name="range121" site="beam121" cutoff="30"/>
    <rangefinder name="range122" site="beam122" cutoff="30"/>
    <rangefinder name="range123" site="beam123" cutoff="30"/>
    <rangefinder name="range124" site="beam124" cutoff="30"/>
    <rangefinder name="range125" site="beam125" cutoff="30"/>
    <rangefinder name="range126" site="beam126" cutoff="30"/>
    <rangefinder name="range127" site="beam127" cutoff="30"/>
    <rangefinder name="range128" site="beam128" cutoff="30"/>
    <rangefinder name="range129" site="beam129" cutoff="30"/>
    <rangefinder name="range130" site="beam130" cutoff="30"/>
    <rangefinder name="range131" site="beam131" cutoff="30"/>
    <rangefinder name="range132" site="beam132" cutoff="30"/>
    <rangefinder name="range133" site="beam133" cutoff="30"/>
    <rangefinder name="range134" site="beam134" cutoff="30"/>
    <rangefinder name="range135" site="beam135" cutoff="30"/>
    <rangefinder name="range136" site="beam136" cutoff="30"/>
    <rangefinder name="range137" site="beam137" cutoff="30"/>
    <rangefinder name="range138" site="beam138" cutoff="30"/>
    <rangefinder name="range139" site="beam139" cutoff="30"/>
    <rangefinder name="range140" site="beam140" cutoff="30"/>
    <rangefinder name="range141" site="beam141" cutoff="30"/>
    <rangefinder name="range142" site="beam142" cutoff="30"/>
    <rangefinder name="range143" site="beam143" cutoff="30"/>
    <rangefinder name="range144" site="beam144" cutoff="30"/>
    <rangefinder name="range145" site="beam145" cutoff="30"/>
    <rangefinder name="range146" site="beam146" cutoff="30"/>
    <rangefinder name="range147" site="beam147" cutoff="30"/>
    <rangefinder name="range148" site="beam148" cutoff="30"/>
    <rangefinder name="range149" site="beam149" cutoff="30"/>
    <rangefinder name="range150" site="beam150" cutoff="30"/>
    <rangefinder name="range151" site="beam151" cutoff="30"/>
    <rangefinder name="range152" site="beam152" cutoff="30"/>
    <rangefinder name="range153" site="beam153" cutoff="30"/>
    <rangefinder name="range154" site="beam154" cutoff="30"/>
    <rangefinder name="range155" site="beam155" cutoff="30"/>
    <rangefinder name="range156" site="beam156" cutoff="30"/>
    <rangefinder name="range157" site="beam157" cutoff="30"/>
    <rangefinder name="range158" site="beam158" cutoff="30"/>
    <rangefinder name="range159" site="beam159" cutoff="30"/>
    <rangefinder name="range160" site="beam160" cutoff="30"/>
    <rangefinder name="range161" site="beam161" cutoff="30"/>
    <rangefinder name="range162" site="beam162" cutoff="30"/>
    <rangefinder name="range163" site="beam163" cutoff="30"/>
    <rangefinder name="range164" site="beam164" cutoff="30"/>
    <rangefinder name="range165" site="beam165" cutoff="30"/>
    <rangefinder name="range166" site="beam166" cutoff="30"/>
    <rangefinder name="range167" site="beam167" cutoff="30"/>
    <rangefinder name="range168" site="beam168" cutoff="30"/>
    <rangefinder name="range169" site="beam169" cutoff="30"/>
    <rangefinder name="range170" site="beam170" cutoff="30"/>
    <rangefinder name="range171" site="beam171" cutoff="30"/>
    <rangefinder name="range172" site="beam172" cutoff="30"/>
    <rangefinder name="range173" site="beam173" cutoff="30"/>
    <rangefinder name="range174" site="beam174" cutoff="30"/>
    <rangefinder name="range175" site="beam175" cutoff="30"/>
    <rangefinder name="range176" site="beam176" cutoff="30"/>
    <rangefinder name="range177" site="beam177" cutoff="30"/>
    <rangefinder name="range178" site="beam178" cutoff="30"/>
    <rangefinder name="range179" site="beam179" cutoff="30"/>
    <rangefinder name="range180" site="beam180" cutoff="30"/>
    <rangefinder name="range181" site="beam181" cutoff="30"/>
    <rangefinder name="range182" site="beam182" cutoff="30"/>
    <rangefinder name="range183" site="beam183" cutoff="30"/>
    <rangefinder name="range184" site="beam184" cutoff="30"/>
    <rangefinder name="range185" site="beam185" cutoff="30"/>
    <rangefinder name="range186" site="beam186" cutoff="30"/>
    <rangefinder name="range187" site="beam187" cutoff="30"/>
    <rangefinder name="range188" site="beam188" cutoff="30"/>
    <rangefinder name="range189" site="beam189" cutoff="30"/>
    <rangefinder name="range190" site="beam190" cutoff="30"/>
    <rangefinder name="range191" site="beam191" cutoff="30"/>
    <rangefinder name="range192" site="beam192" cutoff="30"/>
    <rangefinder name="range193" site="beam193" cutoff="30"/>
    <rangefinder name="range194" site="beam194" cutoff="30"/>
    <rangefinder name="range195" site="beam195" cutoff="30"/>
    <rangefinder name="range196" site="beam196" cutoff="30"/>
    <rangefinder name="range197" site="beam197" cutoff="30"/>
    <rangefinder name="range198" site="beam198" cutoff="30"/>
    <rangefinder name="range199" site="beam199" cutoff="30"/>
    <rangefinder name="range200" site="beam200" cutoff="30"/>
    <rangefinder name="range201" site="beam201" cutoff="30"/>
    <rangefinder name="range202" site="beam202" cutoff="30"/>
    <rangefinder name="range203" site="beam203" cutoff="30"/>
    <rangefinder name="range204" site="beam204" cutoff="30"/>
    <rangefinder name="range205" site="beam205" cutoff="30"/>
    <rangefinder name="range206" site="beam206" cutoff="30"/>
    <rangefinder name="range207" site="beam207" cutoff="30"/>
    <rangefinder name="range208" site="beam208" cutoff="30"/>
    <rangefinder name="range209" site="beam209" cutoff="30"/>
    <rangefinder name="range210" site="beam210" cutoff="30"/>
    <rangefinder name="range211" site="beam211" cutoff="30"/>
    <rangefinder name="range212" site="beam212" cutoff="30"/>
    <rangefinder name="range213" site="beam213" cutoff="30"/>
    <rangefinder name="range214" site="beam214" cutoff="30"/>
    <rangefinder name="range215" site="beam215" cutoff="30"/>
    <rangefinder name="range216" site="beam216" cutoff="30"/>
    <rangefinder name="range217" site="beam217" cutoff="30"/>
    <rangefinder name="range218" site="beam218" cutoff="30"/>
    <rangefinder name="range219" site="beam219" cutoff="30"/>
    <rangefinder name="range220" site="beam220" cutoff="30"/>
    <rangefinder name="range221" site="beam221" cutoff="30"/>
    <rangefinder name="range222" site="beam222" cutoff="30"/>
    <rangefinder name="range223" site="beam223" cutoff="30"/>
    <rangefinder name="range224" site="beam224" cutoff="30"/>
    <rangefinder name="range225" site="beam225" cutoff="30"/>
    <rangefinder name="range226" site="beam226" cutoff="30"/>
    <rangefinder name="range227" site="beam227" cutoff="30"/>
    <rangefinder name="range228" site="beam228" cutoff="30"/>
    <rangefinder name="range229" site="beam229" cutoff="30"/>
    <rangefinder name="range230" site="beam230" cutoff="30"/>
    <rangefinder name="range231" site="beam231" cutoff="30"/>
    <rangefinder name="range232" site="beam232" cutoff="30"/>
    <rangefinder name="range233" site="beam233" cutoff="30"/>
    <rangefinder name="range234" site="beam234" cutoff="30"/>
    <rangefinder name="range235" site="beam235" cutoff="30"/>
    <rangefinder name="range236" site="beam236" cutoff="30"/>
    <rangefinder name="range237" site="beam237" cutoff="30"/>
    <rangefinder name="range238" site="beam238" cutoff="30"/>
    <rangefinder name="range239" site="beam239" cutoff="30"/>
    <rangefinder name="range240" site="beam240" cutoff="30"/>
    <rangefinder name="range241" site="beam241" cutoff="30"/>
    <rangefinder name="range242" site="beam242" cutoff="30"/>
    <rangefinder name="range243" site="beam243" cutoff="30"/>
    <rangefinder name="range244" site="beam244" cutoff="30"/>
    <rangefinder name="range245" site="beam245" cutoff="30"/>
    <rangefinder name="range246" site="beam246" cutoff="30"/>
    <rangefinder name="range247" site="beam247" cutoff="30"/>
    <rangefinder name="range248" site="beam248" cutoff="30"/>
    <rangefinder name="range249" site="beam249" cutoff="30"/>
    <rangefinder name="range250" site="beam250" cutoff="30"/>
    <rangefinder name="range251" site="beam251" cutoff="30"/>
    <rangefinder name="range252" site="beam252" cutoff="30"/>
    <rangefinder name="range253" site="beam253" cutoff="30"/>
    <rangefinder name="range254" site="beam254" cutoff="30"/>
    <rangefinder name="range255" site="beam255" cutoff="30"/>
    <rangefinder name="range256" site="beam256" cutoff="30"/>
    <rangefinder name="range257" site="beam257" cutoff="30"/>
    <rangefinder name="range258" site="beam258" cutoff="30"/>
    <rangefinder name="range259" site="beam259" cutoff="30"/>
    <rangefinder name="range260" site="beam260" cutoff="30"/>
    <rangefinder name="range261" site="beam261" cutoff="30"/>
    <rangefinder name="range262" site="beam262" cutoff="30"/>
    <rangefinder name="range263" site="beam263" cutoff="30"/>
    <rangefinder name="range264" site="beam264" cutoff="30"/>
    <rangefinder name="range265" site="beam265" cutoff="30"/>
    <rangefinder name="range266" site="beam266" cutoff="30"/>
    <rangefinder name="range267" site="beam267" cutoff="30"/>
    <rangefinder name="range268" site="beam268" cutoff="30"/>
    <rangefinder name="range269" site="beam269" cutoff="30"/>
    <rangefinder name="range270" site="beam270" cutoff="30"/>
    <rangefinder name="range271" site="beam271" cutoff="30"/>
    <rangefinder name="range272" site="beam272" cutoff="30"/>
    <rangefinder name="range273" site="beam273" cutoff="30"/>
    <rangefinder name="range274" site="beam274" cutoff="30"/>
    <rangefinder name="range275" site="beam275" cutoff="30"/>
    <rangefinder name="range276" site="beam276" cutoff="30"/>
    <rangefinder name="range277" site="beam277" cutoff="30"/>
    <rangefinder name="range278" site="beam278" cutoff="30"/>
    <rangefinder name="range279" site="beam279" cutoff="30"/>
    <rangefinder name="range280" site="beam280" cutoff="30"/>
    <rangefinder name="range281" site="beam281" cutoff="30"/>
    <rangefinder name="range282" site="beam282" cutoff="30"/>
    <rangefinder name="range283" site="beam283" cutoff="30"/>
    <rangefinder name="range284" site="beam284" cutoff="30"/>
    <rangefinder name="range285" site="beam285" cutoff="30"/>
    <rangefinder name="range286" site="beam286" cutoff="30"/>
    <rangefinder name="range287" site="beam287" cutoff="30"/>
    <rangefinder name="range288" site="beam288" cutoff="30"/>
    <rangefinder name="range289" site="beam289" cutoff="30"/>
    <rangefinder name="range290" site="beam290" cutoff="30"/>
    <rangefinder name="range291" site="beam291" cutoff="30"/>
    <rangefinder name="range292" site="beam292" cutoff="30"/>
    <rangefinder name="range293" site="beam293" cutoff="30"/>
    <rangefinder name="range294" site="beam294" cutoff="30"/>
    <rangefinder name="range295" site="beam295" cutoff="30"/>
    <rangefinder name="range296" site="beam296" cutoff="30"/>
    <rangefinder name="range297" site="beam297" cutoff="30"/>
    <rangefinder name="range298" site="beam298" cutoff="30"/>
    <rangefinder name="range299" site="beam299" cutoff="30"/>
    <rangefinder name="range300" site="beam300" cutoff="30"/>
    <rangefinder name="range301" site="beam301" cutoff="30"/>
    <rangefinder name="range302" site="beam302" cutoff="30"/>
    <rangefinder name="range303" site="beam303" cutoff="30"/>
    <rangefinder name="range304" site="beam304" cutoff="30"/>
    <rangefinder name="range305" site="beam305" cutoff="30"/>
    <rangefinder name="range306" site="beam306" cutoff="30"/>
    <rangefinder name="range307" site="beam307" cutoff="30"/>
    <rangefinder name="range308" site="beam308" cutoff="30"/>
    <rangefinder name="range309" site="beam309" cutoff="30"/>
    <rangefinder name="range310" site="beam310" cutoff="30"/>
    <rangefinder name="range311" site="beam311" cutoff="30"/>
    <rangefinder name="range312" site="beam312" cutoff="30"/>
    <rangefinder name="range313" site="beam313" cutoff="30"/>
    <rangefinder name="range314" site="beam314" cutoff="30"/>
    <rangefinder name="range315" site="beam315" cutoff="30"/>
    <rangefinder name="range316" site="beam316" cutoff="30"/>
    <rangefinder name="range317" site="beam317" cutoff="30"/>
    <rangefinder name="range318" site="beam318" cutoff="30"/>
    <rangefinder name="range319" site="beam319" cutoff="30"/>
    <rangefinder name="range320" site="beam320" cutoff="30"/>
    <rangefinder name="range321" site="beam321" cutoff="30"/>
    <rangefinder name="range322" site="beam322" cutoff="30"/>
    <rangefinder name="range323" site="beam323" cutoff="30"/>
    <rangefinder name="range324" site="beam324" cutoff="30"/>
    <rangefinder name="range325" site="beam325" cutoff="30"/>
    <rangefinder name="range326" site="beam326" cutoff="30"/>
    <rangefinder name="range327" site="beam327" cutoff="30"/>
    <rangefinder name="range328" site="beam328" cutoff="30"/>
    <rangefinder name="range329" site="beam329" cutoff="30"/>
    <rangefinder name="range330" site="beam330" cutoff="30"/>
    <rangefinder name="range331" site="beam331" cutoff="30"/>
    <rangefinder name="range332" site="beam332" cutoff="30"/>
    <rangefinder name="range333" site="beam333" cutoff="30"/>
    <rangefinder name="range334" site="beam334" cutoff="30"/>
    <rangefinder name="range335" site="beam335" cutoff="30"/>
    <rangefinder name="range336" site="beam336" cutoff="30"/>
    <rangefinder name="range337" site="beam337" cutoff="30"/>
    <rangefinder name="range338" site="beam338" cutoff="30"/>
    <rangefinder name="range339" site="beam339" cutoff="30"/>
    <rangefinder name="range340" site="beam340" cutoff="30"/>
    <rangefinder name="range341" site="beam341" cutoff="30"/>
    <rangefinder name="range342" site="beam342" cutoff="30"/>
    <rangefinder name="range343" site="beam343" cutoff="30"/>
    <rangefinder name="range344" site="beam344" cutoff="30"/>
    <rangefinder name="range345" site="beam345" cutoff="30"/>
    <rangefinder name="range346" site="beam346" cutoff="30"/>
    <rangefinder name="range347" site="beam347" cutoff="30"/>
    <rangefinder name="range348" site="beam348" cutoff="30"/>
    <rangefinder name="range349" site="beam349" cutoff="30"/>
    <rangefinder name="range350" site="beam350" cutoff="30"/>
    <rangefinder name="range351" site="beam351" cutoff="30"/>
    <rangefinder name="range352" site="beam352" cutoff="30"/>
    <rangefinder name="range353" site="beam353" cutoff="30"/>
    <rangefinder name="range354" site="beam354" cutoff="30"/>
    <rangefinder name="range355" site="beam355" cutoff="30"/>
    <rangefinder name="range356" site="beam356" cutoff="30"/>
    <rangefinder name="range357" site="beam357" cutoff="30"/>
    <rangefinder name="range358" site="beam358" cutoff="30"/>
    <rangefinder name="range359" site="beam359" cutoff="30"/>
    <!-- lidar sensors end -->
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0 0.1 1 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
