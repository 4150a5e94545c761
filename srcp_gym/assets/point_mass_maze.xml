<mujoco model="point_mass_maze">
  <!-- URLB's four-room maze (docs/design.md §2): dm_control's suite skybox, visual settings and
       materials; boundary walls are inward-facing planes ("decoration"), the two crossing
       inner walls translucent boxes ("site"). Loaded with dm_control.suite.common.ASSETS. -->
  <include file="./common/skybox.xml"/>
  <include file="./common/visual.xml"/>
  <include file="./common/materials.xml"/>
  <option timestep="0.02"/>
  <default>
    <joint type="slide" limited="true" range="-.29 .29" damping="1"/>
    <motor gear=".1" ctrlrange="-1 1" ctrllimited="true"/>
    <default class="inner_wall">
      <geom type="box" material="site"/>
    </default>
  </default>
  <worldbody>
    <light name="light" pos="0 0 1"/>
    <camera name="fixed" pos="0 0 .75" quat="1 0 0 0"/>
    <geom name="ground" type="plane" pos="0 0 0" size=".3 .3 .1" material="grid"/>
    <geom name="wall_left" type="plane" pos="-.3 0 .02" zaxis="1 0 0" size=".02 .3 .02"
          material="decoration"/>
    <geom name="wall_bottom" type="plane" pos="0 -.3 .02" zaxis="0 1 0" size=".3 .02 .02"
          material="decoration"/>
    <geom name="wall_right" type="plane" pos=".3 0 .02" zaxis="-1 0 0" size=".02 .3 .02"
          material="decoration"/>
    <geom name="wall_top" type="plane" pos="0 .3 .02" zaxis="0 -1 0" size=".3 .02 .02"
          material="decoration"/>
    <geom name="maze_x" class="inner_wall" pos="0 0 .02" size=".02 .18 .02"/>
    <geom name="maze_y" class="inner_wall" pos="0 0 .02" size=".18 .02 .02"/>
    <body name="pointmass" pos="0 0 .01">
      <joint name="root_x" axis="1 0 0"/>
      <joint name="root_y" axis="0 1 0"/>
      <geom name="pointmass" type="sphere" size=".01" material="self" mass=".3"/>
    </body>
    <geom name="target" type="sphere" pos=".15 .15 .01" size=".015" material="target"
          contype="0" conaffinity="0"/>
  </worldbody>
  <tendon>
    <fixed name="t1">
      <joint joint="root_x" coef="1"/>
      <joint joint="root_y" coef="0"/>
    </fixed>
    <fixed name="t2">
      <joint joint="root_x" coef="0"/>
      <joint joint="root_y" coef="1"/>
    </fixed>
  </tendon>
  <actuator>
    <motor name="t1" tendon="t1"/>
    <motor name="t2" tendon="t2"/>
  </actuator>
</mujoco>
