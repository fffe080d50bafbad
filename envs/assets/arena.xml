<!-- Floor, two slanted side walls and a back wall; a light and the "track" camera on the arm. -->
<mujoco>
  <light name="light" directional="true" diffuse=".4 .4 .4" pos="0 -0.2 1" mode="targetbody"
         target="body0" specular=".3 .3 .3" castshadow="false"/>
  <camera name="track" mode="targetbody" pos="0 -1 0.45" target="body0" fovy="58" ipd="0.068"/>
  <geom name="floor" type="plane" pos="0 0 0" size=".4 .2 10" material="grid"/>
  <geom name="wall1" type="plane" pos="-.682843 0 .282843" size=".4 .2 10" zaxis="1 0 1"
        material="grid"/>
  <geom name="wall2" type="plane" pos=".682843 0 .282843" size=".4 .2 10" zaxis="-1 0 1"
        material="grid"/>
  <geom name="background" type="plane" pos="0 .2 .5" size="1 .5 10" zaxis="0 -1 0"
        material="grid"/>
</mujoco>
