<mujoco model="point_mass_maze">
  <!-- A planar point mass in a square arena split by two crossing walls (URLB maze, DESIGN.md §2). -->
  <option timestep="0.02">
    <flag contact="enable"/>
  </option>
  <visual>
    <quality shadowsize="2048"/>
    <headlight ambient=".4 .4 .4" diffuse=".8 .8 .8" specular="0.1 0.1 0.1"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".1 .2 .3" rgb2=".2 .3 .4"
             width="300" height="300" mark="edge" markrgb=".2 .3 .4"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance=".2"/>
    <material name="wall" rgba=".6 .6 .6 1"/>
    <material name="self" rgba=".7 .5 .3 1"/>
    <material name="target" rgba=".6 .3 .3 1"/>
  </asset>
  <default>
    <joint type="slide" limited="true" range="-.29 .29" damping="1"/>
    <motor gear=".1" ctrlrange="-1 1" ctrllimited="true"/>
    <geom contype="1" conaffinity="1"/>
  </default>
  <worldbody>
    <light name="light" pos="0 0 1"/>
    <camera name="fixed" pos="0 0 .75" quat="1 0 0 0"/>
    <geom name="ground" type="plane" pos="0 0 0" size=".3 .3 .1" material="grid"/>
    <geom name="wall_left" type="box" pos="-.3 0 .02" size=".02 .3 .02" material="wall"/>
    <geom name="wall_bottom" type="box" pos="0 -.3 .02" size=".3 .02 .02" material="wall"/>
    <geom name="wall_right" type="box" pos=".3 0 .02" size=".02 .3 .02" material="wall"/>
    <geom name="wall_top" type="box" pos="0 .3 .02" size=".3 .02 .02" material="wall"/>
    <geom name="maze_x" type="box" pos="0 0 .02" size=".02 .18 .02" material="wall"/>
    <geom name="maze_y" type="box" pos="0 0 .02" size=".18 .02 .02" material="wall"/>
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
