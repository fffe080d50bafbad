<!-- ReacherTurn-v2: turn a free spinner until its tip site reaches a target on its circle. -->
<mujoco model="reacher_turn">
  <include file="common.xml"/>
  <worldbody>
    <include file="arena.xml"/>
    <include file="arm.xml"/>
    <body name="spinner" pos=".35 0 .25">
      <joint name="hinge" axis="0 -1 0" limited="false" frictionloss=".1" damping="3"/>
      <geom name="cap1" type="capsule" size=".04 .09" pos=".02 0 0" material="self"/>
      <geom name="cap2" type="capsule" size=".04 .09" pos="-.02 0 0" material="self"/>
      <site name="tip" type="sphere" size=".03" pos="0 0 .14" material="effector"/>
      <geom name="spinner_decoration" type="cylinder" fromto="0 -.045 0 0 .045 0" size=".02"
            material="decoration"/>
    </body>
    <include file="target.xml"/>
  </worldbody>
  <include file="motors.xml"/>
</mujoco>
