<!-- Smoke-test scene: a 10 cm box dropped from 30 cm onto a plane. -->
<mujoco model="box_on_plane">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="1 1 0.1" rgba="0.8 0.8 0.8 1"/>
    <body name="box" pos="0 0 0.3">
      <freejoint/>
      <geom name="box" type="box" size="0.05 0.05 0.05" density="500" rgba="0.8 0.3 0.2 1"/>
    </body>
  </worldbody>
</mujoco>
