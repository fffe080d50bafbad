<!-- ReacherVertical-v2: bring the fingertip to a target in the arm's plane. -->
<mujoco model="reacher_vertical">
  <include file="common.xml"/>
  <worldbody>
    <include file="arena.xml"/>
    <include file="arm.xml"/>
    <include file="target.xml"/>
  </worldbody>
  <include file="motors.xml"/>
</mujoco>
