<!--
  COMAN+-like humanoid standing on a flat floor (paper scenario #3/#4: two plane contacts).
  The robot is included first so that it is the first body under <worldbody>.
-->
<mujoco model="comanplus_floor">
  <include file="comanplus.xml"/>
  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <!-- floor at z = 0; friction 1.0 (MuJoCo takes the larger of the two geoms' friction) -->
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="2"
          friction="1 0.005 0.0001" solref="0.002 1"/>
  </worldbody>
</mujoco>
