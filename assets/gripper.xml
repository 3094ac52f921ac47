<!-- Floating parallel-jaw gripper, included by the task scenes inside their worldbody
     (<include file="gripper.xml"/>: MuJoCo copies the children of this file's <mujoco> there).
     The hand is a mocap body (kinematic); its origin is the grip point between the fingertips.
     Hand and fingers do not collide: grasps are welds toggled at run time (see core/src/sim/world.rs). -->
<mujoco>
    <body name="hand" mocap="true" pos="-0.05 0 1.05">
      <geom name="palm" type="box" pos="0 0 0.075" size="0.014 0.056 0.012" rgba="0.22 0.23 0.27 1" contype="0" conaffinity="0"/>
      <geom name="wrist" type="cylinder" pos="0 0 0.115" size="0.022 0.03" rgba="0.35 0.36 0.4 1" contype="0" conaffinity="0"/>
      <body name="finger_left" pos="0 0 0">
        <joint name="finger_left" type="slide" axis="0 1 0" range="0 0.045" damping="2"/>
        <geom name="finger_left" type="box" pos="0 0.005 0.03" size="0.009 0.005 0.036" mass="0.03" rgba="0.75 0.76 0.8 1" contype="0" conaffinity="0"/>
      </body>
      <body name="finger_right" pos="0 0 0">
        <joint name="finger_right" type="slide" axis="0 -1 0" range="0 0.045" damping="2"/>
        <geom name="finger_right" type="box" pos="0 -0.005 0.03" size="0.009 0.005 0.036" mass="0.03" rgba="0.75 0.76 0.8 1" contype="0" conaffinity="0"/>
      </body>
    </body>
</mujoco>
