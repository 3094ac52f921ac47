<!-- Object Rearrangement: bread and can start in the source bin (-y); the target bin (+y) has
     cross dividers; bread goes to the +x/-y compartment, the can to the +x/+y one.
     Bin layout after robosuite's PickPlace (see shared/reference/sim-task-facts.md). -->
<mujoco model="object_rearrangement">
  <compiler angle="radian"/>
  <option timestep="0.002" impratio="20" cone="elliptic" gravity="0 0 -9.81"/>
  <default>
    <geom friction="1 0.005 0.0001"/>
    <default class="bin"><geom type="box" rgba="0.45 0.36 0.28 1"/></default>
    <default class="divider"><geom type="box" rgba="0.6 0.5 0.4 1"/></default>
  </default>
  <worldbody>
    <light pos="0.3 -0.3 2.5" dir="-0.1 0.1 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.24 0.26 0.3 1" contype="0" conaffinity="0"/>
    <geom name="table" type="box" pos="0.1 0 0.74" size="0.45 0.65 0.04" rgba="0.55 0.47 0.38 1"/>
    <!-- source bin: centre (0.1, -0.25), floor top z = 0.8 -->
    <geom class="bin" name="src_floor" pos="0.1 -0.25 0.79" size="0.2 0.25 0.01"/>
    <geom class="bin" name="src_wall_px" pos="0.3 -0.25 0.85" size="0.01 0.25 0.05"/>
    <geom class="bin" name="src_wall_nx" pos="-0.1 -0.25 0.85" size="0.01 0.25 0.05"/>
    <geom class="bin" name="src_wall_py" pos="0.1 0.0 0.85" size="0.2 0.01 0.05"/>
    <geom class="bin" name="src_wall_ny" pos="0.1 -0.5 0.85" size="0.2 0.01 0.05"/>
    <!-- target bin: centre (0.1, 0.28), dividers at x = 0.1 and y = 0.28 -->
    <geom class="bin" name="dst_floor" pos="0.1 0.28 0.79" size="0.2 0.25 0.01"/>
    <geom class="bin" name="dst_wall_px" pos="0.3 0.28 0.85" size="0.01 0.25 0.05"/>
    <geom class="bin" name="dst_wall_nx" pos="-0.1 0.28 0.85" size="0.01 0.25 0.05"/>
    <geom class="bin" name="dst_wall_py" pos="0.1 0.53 0.85" size="0.2 0.01 0.05"/>
    <geom class="bin" name="dst_wall_ny" pos="0.1 0.03 0.85" size="0.2 0.01 0.05"/>
    <geom class="divider" name="dst_div_x" pos="0.1 0.28 0.825" size="0.005 0.25 0.025"/>
    <geom class="divider" name="dst_div_y" pos="0.1 0.28 0.825" size="0.2 0.005 0.025"/>
    <body name="bread" pos="0.149 -0.3725 0.821">
      <freejoint name="bread"/>
      <geom name="bread" type="box" size="0.045 0.025 0.02" density="50" friction="0.95 0.3 0.1" condim="4" rgba="0.82 0.6 0.32 1"/>
    </body>
    <body name="can" pos="0.1975 -0.1275 0.841">
      <freejoint name="can"/>
      <geom name="can" type="cylinder" size="0.03 0.04" density="100" friction="0.95 0.3 0.1" condim="4" rgba="0.75 0.15 0.15 1"/>
    </body>
    <include file="gripper.xml"/>
  </worldbody>
  <equality>
    <weld name="grasp_bread" body1="hand" body2="bread" active="false" solref="0.004 1" solimp="0.95 0.99 0.001"/>
    <weld name="grasp_can" body1="hand" body2="can" active="false" solref="0.004 1" solimp="0.95 0.99 0.001"/>
  </equality>
  <actuator>
    <position name="finger_left" joint="finger_left" kp="300" kv="8" ctrlrange="0 0.045"/>
    <position name="finger_right" joint="finger_right" kp="300" kv="8" ctrlrange="0 0.045"/>
  </actuator>
</mujoco>
