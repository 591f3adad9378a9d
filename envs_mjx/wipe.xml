<!-- Wipe: the table-top scene of scene.xml (keep the two in sync) with the wiping-tool Panda
(panda_wipe.xml). The stains are not geoms: they are markers in the env state (wipe.py), so the
only contacts are tool-table. -->
<mujoco model="wipe">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="implicitfast" iterations="4" ls_iterations="6"
          cone="pyramidal">
    <flag eulerdamp="disable"/>
  </option>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <include file="panda_wipe.xml"/>
  <worldbody>
    <light pos="0 0 2.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.3 0.3 0.35 1" contype="0" conaffinity="0"/>
    <body name="table" pos="0 0 0.8">
      <geom name="table_top" type="plane" size="0.4 0.4 0.01" rgba="0.7 0.6 0.5 1"
            contype="1" conaffinity="3" condim="3" friction="1 0.005 0.0001"/>
      <geom name="table_body" type="box" size="0.4 0.4 0.39" pos="0 0 -0.4" rgba="0.7 0.6 0.5 1"
            contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
