<!-- The target: a massless, contact-free ball. Tasks move it by editing its body position. -->
<mujoco>
  <body name="target" pos="0 0 0.3">
    <geom name="target" type="sphere" pos="0 0 0" size=".04" mass="0" contype="0" conaffinity="0"
          material="target"/>
  </body>
</mujoco>
