<!-- Torque motors on both arm joints; the action box is [-1, 1]^2. -->
<mujoco>
  <actuator>
    <motor name="shoulder" joint="joint0" gear="200.0" ctrllimited="true" ctrlrange="-1.0 1.0"/>
    <motor name="elbow" joint="joint1" gear="200.0" ctrllimited="true" ctrlrange="-1.0 1.0"/>
  </actuator>
</mujoco>
