<!-- Door: a hinged door with an L-shaped lever handle and a latch, standing on the table.

Door-local frame (body "door", origin on the hinge axis at table height; its pose is
randomised per env through the model's body_pos/body_quat): the closed panel lies in the plane
x = 0 and extends from the hinge toward -y; the robot stands at -x. The door opens by turning
clockwise about +z (joint axis -z), so the free edge swings toward the robot.
Handle: a stem along -x from a pivot on the panel's robot-side face, then a lever bar along +y
(toward the hinge). Turning the lever down (joint axis -x) releases the latch, an equality
constraint that pins the door hinge at 0 (the env switches it, see door.py).
Contacts: only explicit pairs (finger pads and hand with the lever bar, hand with the panel);
the frame is visual only.
-->
<mujoco model="door">
  <include file="scene.xml"/>
  <default>
    <default class="door_visual">
      <geom contype="0" conaffinity="0" group="1" rgba="0.55 0.35 0.2 1"/>
    </default>
    <default class="door_solid">
      <geom contype="0" conaffinity="0" group="3"/>
    </default>
  </default>
  <worldbody>
    <body name="door" pos="0.13 0.19 0.8" quat="1 0 0 0">
      <!-- Frame: two posts and a lintel, visual only. -->
      <geom name="post_hinge" class="door_visual" type="box" size="0.02 0.02 0.23" pos="0 0.03 0.23"/>
      <geom name="post_free" class="door_visual" type="box" size="0.02 0.02 0.23" pos="0 -0.39 0.23"/>
      <geom name="lintel" class="door_visual" type="box" size="0.02 0.23 0.02" pos="0 -0.18 0.48"/>
      <body name="panel">
        <joint name="door_hinge" type="hinge" axis="0 0 -1" range="0 1.8" damping="1.0"
               armature="0.01"/>
        <geom name="panel" class="door_solid" type="box" size="0.01 0.18 0.20" pos="0 -0.18 0.22"
              mass="1.5" rgba="0.8 0.65 0.45 1" group="1"/>
        <body name="handle" pos="-0.01 -0.32 0.20">
          <joint name="handle_hinge" type="hinge" axis="-1 0 0" range="0 1.4" damping="0.02"
                 stiffness="0.15" springref="-0.3" armature="0.001"/>
          <geom name="handle_base" class="door_visual" type="cylinder" size="0.025 0.005"
                pos="-0.005 0 0" euler="0 1.5707963 0" mass="0.005" rgba="0.7 0.7 0.7 1"/>
          <geom name="handle_stem" class="door_visual" type="capsule" size="0.012"
                fromto="0 0 0 -0.12 0 0" mass="0.01" rgba="0.7 0.7 0.7 1"/>
          <geom name="handle_bar" class="door_solid" type="capsule" size="0.013"
                fromto="-0.12 0 0 -0.12 0.12 0" mass="0.02" rgba="0.7 0.7 0.7 1" group="1"/>
          <site name="handle_grip" pos="-0.12 0.08 0" size="0.008" rgba="0 1 0 0.6" group="2"/>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <pair geom1="left_pad" geom2="handle_bar" condim="3" friction="1.5 1.5 0.005 0.0001 0.0001"
          solref="0.02 1" solimp="0.95 0.99 0.001"/>
    <pair geom1="right_pad" geom2="handle_bar" condim="3" friction="1.5 1.5 0.005 0.0001 0.0001"
          solref="0.02 1" solimp="0.95 0.99 0.001"/>
    <pair geom1="hand_capsule" geom2="handle_bar" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair geom1="hand_capsule" geom2="panel" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
  </contact>
  <equality>
    <!-- The latch: door_hinge = 0 while active. -->
    <joint name="latch" joint1="door_hinge" polycoef="0 0 0 0 0" solref="0.01 1"/>
  </equality>
</mujoco>
