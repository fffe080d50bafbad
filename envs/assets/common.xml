<!--
Shared by every reacher task: physics options, visual settings and the arena.
Physics: RK4 at 10 ms, gravity along -z (the arm moves in the vertical x-z plane).
Rendering: multisampling is off (offsamples=0), which makes a 64x64 offscreen frame about three
times cheaper on a software renderer; the DynE reference rendered with MuJoCo's default of 4.
-->
<mujoco>
  <include file="materials.xml"/>
  <compiler angle="radian" inertiafromgeom="true"/>
  <option gravity="0 0 -9.81" integrator="RK4" timestep="0.01"/>
  <visual>
    <headlight ambient=".4 .4 .4" diffuse=".8 .8 .8" specular="0.1 0.1 0.1"/>
    <map znear=".01"/>
    <quality shadowsize="2048" offsamples="0"/>
  </visual>
  <default>
    <joint armature="1" damping="1"/>
  </default>
</mujoco>
