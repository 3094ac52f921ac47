<!-- Bimodal Square: a square nut with a real hole and two square pegs, left (+y) and right (-y).
     Geometry after robosuite's NutAssemblySquare (see shared/reference/sim-task-facts.md). -->
<mujoco model="bimodal_square">
  <compiler angle="radian"/>
  <option timestep="0.002" impratio="20" cone="elliptic" gravity="0 0 -9.81"/>
  <default>
    <geom friction="1 0.005 0.0001"/>
    <default class="nut">
      <geom type="box" density="100" friction="0.95 0.3 0.1" condim="4" rgba="0.86 0.62 0.18 1"/>
    </default>
  </default>
  <worldbody>
    <light pos="0.3 -0.5 2.5" dir="-0.1 0.2 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.24 0.26 0.3 1" contype="0" conaffinity="0"/>
    <geom name="table" type="box" pos="0 0 0.77" size="0.8 0.8 0.05" rgba="0.55 0.47 0.38 1"/>
    <geom name="peg_left" type="box" pos="0.23 0.10 0.85" size="0.016 0.016 0.1" rgba="0.25 0.5 0.85 1"/>
    <geom name="peg_right" type="box" pos="0.23 -0.10 0.85" size="0.016 0.016 0.1" rgba="0.85 0.3 0.28 1"/>
    <body name="nut" pos="-0.1 0 0.83">
      <freejoint name="nut"/>
      <geom class="nut" name="nut_bar_px" pos="0.03325 0 0" size="0.0105 0.04375 0.01"/>
      <geom class="nut" name="nut_bar_nx" pos="-0.03325 0 0" size="0.0105 0.04375 0.01"/>
      <geom class="nut" name="nut_bar_py" pos="0 0.03325 0" size="0.03125 0.0105 0.01"/>
      <geom class="nut" name="nut_bar_ny" pos="0 -0.03325 0" size="0.03125 0.0105 0.01"/>
      <geom class="nut" name="nut_handle" pos="0.054 0 0" size="0.02525 0.015875 0.01"/>
    </body>
    <include file="gripper.xml"/>
  </worldbody>
  <equality>
    <weld name="grasp_nut" body1="hand" body2="nut" active="false" solref="0.004 1" solimp="0.95 0.99 0.001"/>
  </equality>
  <actuator>
    <position name="finger_left" joint="finger_left" kp="300" kv="8" ctrlrange="0 0.045"/>
    <position name="finger_right" joint="finger_right" kp="300" kv="8" ctrlrange="0 0.045"/>
  </actuator>
</mujoco>
