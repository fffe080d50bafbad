<!-- ReacherPush-v2: push a free box along the floor to a target. -->
<mujoco model="reacher_push">
  <include file="common.xml"/>
  <worldbody>
    <include file="arena.xml"/>
    <include file="arm.xml"/>
    <body name="box0" pos="0 0 0">
      <joint name="box0_x" type="slide" axis="1 0 0" limited="false" damping="0" stiffness="0"/>
      <joint name="box0_z" type="slide" axis="0 0 1" limited="false" damping="0" stiffness="0"/>
      <joint name="box0_y" type="hinge" axis="0 1 0" limited="false" damping="0" stiffness="0"/>
      <geom name="box0" type="box" size=".04 .04 .04" material="self"/>
    </body>
    <include file="target.xml"/>
  </worldbody>
  <include file="motors.xml"/>
</mujoco>
