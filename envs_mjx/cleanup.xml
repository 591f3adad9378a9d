<!-- Cleanup: a jello box (pushed to the table-corner target), a spam can (put in the wooden box)
and an open wooden box, on the table. Sizes as MAPLE's Cleanup: push box [.035 .0425 .0125]*1.2,
pick-and-place box [.04 .022 .033]*0.75, bin inner half extents 0.10 x 0.15 at (-0.175, -0.175).
Contacts: the objects touch the table through contype/conaffinity (so the table's randomised
friction applies) and everything else only through explicit pairs: pads-can, pads-jello,
can-jello, can-walls. The bin floor is the table (its plate is visual only).
-->
<mujoco model="cleanup">
  <include file="scene.xml"/>
  <default>
    <default class="object">
      <geom contype="2" conaffinity="0" condim="3" friction="1 0.005 0.0001"/>
    </default>
    <default class="wall">
      <geom type="box" contype="0" conaffinity="0" rgba="0.6 0.42 0.25 1"/>
    </default>
  </default>
  <worldbody>
    <body name="jello" pos="0.05 0.08 0.815">
      <freejoint name="jello_joint"/>
      <geom name="jello" class="object" type="box" size="0.042 0.051 0.015" mass="0.1"
            rgba="0.85 0.15 0.25 1"/>
    </body>
    <body name="can" pos="0.05 -0.08 0.825">
      <freejoint name="can_joint"/>
      <geom name="can" class="object" type="box" size="0.03 0.0165 0.025" mass="0.15"
            rgba="0.2 0.35 0.75 1"/>
    </body>
    <body name="bin" pos="-0.175 -0.175 0.8">
      <geom name="bin_floor" class="wall" size="0.11 0.16 0.0015" pos="0 0 0.0015"
            rgba="0.7 0.52 0.33 1"/>
      <geom name="bin_wall_px" class="wall" size="0.005 0.16 0.025" pos="0.105 0 0.025"/>
      <geom name="bin_wall_nx" class="wall" size="0.005 0.16 0.025" pos="-0.105 0 0.025"/>
      <geom name="bin_wall_py" class="wall" size="0.11 0.005 0.025" pos="0 0.155 0.025"/>
      <geom name="bin_wall_ny" class="wall" size="0.11 0.005 0.025" pos="0 -0.155 0.025"/>
    </body>
    <!-- The jello box's target (MAPLE: table centre + (-0.15, 0.15)), visual only. -->
    <site name="target" pos="-0.15 0.15 0.801" type="cylinder" size="0.10 0.0005"
          rgba="0.2 0.8 0.3 0.6"/>
  </worldbody>
  <contact>
    <pair geom1="left_pad" geom2="can" condim="3" friction="1.5 1.5 0.005 0.0001 0.0001"
          solref="0.02 1" solimp="0.95 0.99 0.001"/>
    <pair geom1="right_pad" geom2="can" condim="3" friction="1.5 1.5 0.005 0.0001 0.0001"
          solref="0.02 1" solimp="0.95 0.99 0.001"/>
    <pair geom1="left_pad" geom2="jello" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair geom1="right_pad" geom2="jello" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair geom1="can" geom2="jello" condim="3" friction="0.8 0.8 0.005 0.0001 0.0001"/>
    <pair geom1="can" geom2="bin_wall_px" condim="3"/>
    <pair geom1="can" geom2="bin_wall_nx" condim="3"/>
    <pair geom1="can" geom2="bin_wall_py" condim="3"/>
    <pair geom1="can" geom2="bin_wall_ny" condim="3"/>
  </contact>
</mujoco>
