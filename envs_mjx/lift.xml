<mujoco model="lift">
  <include file="scene.xml"/>
  <worldbody>
    <body name="cube" pos="0 0 0.82">
      <freejoint name="cube_joint"/>
      <geom name="cube" type="box" size="0.02 0.02 0.02" mass="0.05" rgba="0.8 0.2 0.2 1"
            contype="2" conaffinity="1" condim="3" friction="1 0.005 0.0001"/>
    </body>
  </worldbody>
</mujoco>
