<!-- The two-link arm: shoulder 25 cm above the floor, links of 20 cm, a fingertip sphere. -->
<mujoco>
  <body name="body0" pos="0 0 0.25">
    <joint name="joint0" type="hinge" axis="0 -1 0" pos="0 0 0" limited="false"/>
    <geom name="link0" type="capsule" fromto="0 0 0 0.2 0 0" size=".02" material="self"/>
    <body name="body1" pos="0.2 0 0">
      <joint name="joint1" type="hinge" axis="0 -1 0" pos="0 0 0" limited="true" range="-3.0 3.0"/>
      <geom name="link1" type="capsule" fromto="0 0 0 0.2 0 0" size=".02" material="self"/>
      <body name="fingertip" pos="0.21 0 0">
        <geom name="fingertip" type="sphere" pos="0 0 0" size=".02" material="effector"/>
      </body>
    </body>
  </body>
</mujoco>
