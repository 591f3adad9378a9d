<!--
Franka Emika Panda with a wiping tool instead of the gripper (Wipe task), written for impjax.

The arm (link0 ... link7, joints, inertias, actuators tau1-7) is a copy of panda.xml and must stay
identical to it (tests/test_tasks.py checks this); see panda.xml for the sources of kinematics,
inertial parameters and limits. The hand carries a flat square pad (8 x 8 cm) instead of the
fingers: no finger joints or actuators, so the env's gripper is a no-op (MAPLE's WipingGripper has
0 DoF). Only the tool makes contacts.
-->
<mujoco model="panda">
  <default>
    <default class="panda">
      <joint armature="0.1" damping="0.5" frictionloss="0"/>
      <geom contype="0" conaffinity="0" group="1" density="0" rgba="0.95 0.95 0.95 1"/>
      <default class="tool">
        <!-- MAPLE's tool friction (0.001): the table's (randomised) friction wins MuJoCo's max rule. -->
        <geom contype="1" conaffinity="1" condim="3" friction="0.001 0.005 0.0001" group="1"
              solref="0.04 1" solimp="0.5 0.95 0.004" priority="0" rgba="0.2 0.4 0.8 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" pos="-0.56 0 0.912" childclass="panda">
      <inertial mass="0.629769" pos="-0.041018 -0.00014 0.049974"
                fullinertia="0.00315 0.00388 0.004285 8.2904e-07 0.00015 8.2299e-06"/>
      <geom type="cylinder" size="0.06 0.07" pos="0 0 0.07"/>
      <body name="link1" pos="0 0 0.333">
        <inertial mass="4.970684" pos="0.003875 0.002081 -0.04762"
                  fullinertia="0.70337 0.70661 0.0091170 -0.00013900 0.0067720 0.019169"/>
        <joint name="joint1" range="-2.8973 2.8973"/>
        <geom type="capsule" size="0.06" fromto="0 0 -0.19 0 0 0"/>
        <body name="link2" quat="0.70710678 -0.70710678 0 0">
          <inertial mass="0.646926" pos="-0.003141 -0.02872 0.003495"
                    fullinertia="0.0079620 2.8110e-02 2.5995e-02 -3.925e-3 1.0254e-02 7.04e-4"/>
          <joint name="joint2" range="-1.7628 1.7628"/>
          <geom type="capsule" size="0.06" fromto="0 0 0 0 -0.19 0"/>
          <body name="link3" pos="0 -0.316 0" quat="0.70710678 0.70710678 0 0">
            <inertial mass="3.228604" pos="2.7518e-02 3.9252e-02 -6.6502e-02"
                      fullinertia="3.7242e-02 3.6155e-02 1.0830e-02 -4.761e-03 -1.1396e-02 -1.2805e-02"/>
            <joint name="joint3" range="-2.8973 2.8973"/>
            <geom type="capsule" size="0.06" fromto="0 0 -0.12 0 0 0"/>
            <body name="link4" pos="0.0825 0 0" quat="0.70710678 0.70710678 0 0">
              <inertial mass="3.587895" pos="-5.317e-02 1.04419e-01 2.7454e-02"
                        fullinertia="2.5853e-02 1.9552e-02 2.8323e-02 7.796e-03 -1.332e-03 8.641e-03"/>
              <joint name="joint4" range="-3.0718 -0.0698"/>
              <geom type="capsule" size="0.06" fromto="0 0 0 -0.0825 0.12 0"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.70710678 -0.70710678 0 0">
                <inertial mass="1.225946" pos="-1.1953e-02 4.1065e-02 -3.8437e-02"
                          fullinertia="3.5549e-02 2.9474e-02 8.627e-03 -2.117e-03 -4.037e-03 2.29e-04"/>
                <joint name="joint5" range="-2.8973 2.8973"/>
                <geom type="capsule" size="0.05" fromto="0 0 -0.25 0 0 0"/>
                <body name="link6" quat="0.70710678 0.70710678 0 0">
                  <inertial mass="1.666555" pos="6.0149e-02 -1.4117e-02 -1.0517e-02"
                            fullinertia="1.964e-03 4.354e-03 5.433e-03 1.09e-04 -1.158e-03 3.41e-04"/>
                  <joint name="joint6" range="-0.0175 3.7525"/>
                  <geom type="capsule" size="0.05" fromto="0 0 0 0.088 0 0"/>
                  <body name="link7" pos="0.088 0 0" quat="0.70710678 0.70710678 0 0">
                    <inertial mass="0.735522" pos="1.0517e-02 -4.252e-03 6.1597e-02"
                              fullinertia="1.2516e-02 1.0027e-02 4.815e-03 -4.28e-04 -1.196e-03 -7.41e-04"/>
                    <joint name="joint7" range="-2.8973 2.8973"/>
                    <geom type="cylinder" size="0.045 0.03" pos="0 0 0.07"/>
                    <!-- Flange at d = 0.107; the hand is mounted rotated -45 deg about z. -->
                    <!-- The wiping tool replaces the fingers: a flat square pad whose bottom face is
                         the EE site (its footprint wipes the stains, see wipe.py). A box, not a
                         disc: MJX's float32 plane-cylinder contact is ill-conditioned for a disc
                         parallel to the plane (contact distances jump by up to the radius). -->
                    <body name="hand" pos="0 0 0.107" quat="0.9238795 0 0 -0.3826834">
                      <inertial mass="0.83" pos="-0.01 0 0.04" diaginertia="0.0012 0.0027 0.0019"/>
                      <geom name="hand_capsule" type="capsule" size="0.028"
                            fromto="0 -0.075 0.035 0 0.075 0.035" rgba="0.9 0.9 0.9 1"/>
                      <geom name="tool_stem" type="cylinder" size="0.015 0.02" pos="0 0 0.07"
                            rgba="0.3 0.3 0.3 1"/>
                      <geom name="wipe_tool" class="tool" type="box" size="0.04 0.04 0.008"
                            pos="0 0 0.0954"/>
                      <site name="grip_site" pos="0 0 0.1034" size="0.006" rgba="1 0 0 0.5" group="2"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="tau1" joint="joint1" ctrlrange="-87 87"/>
    <motor name="tau2" joint="joint2" ctrlrange="-87 87"/>
    <motor name="tau3" joint="joint3" ctrlrange="-87 87"/>
    <motor name="tau4" joint="joint4" ctrlrange="-87 87"/>
    <motor name="tau5" joint="joint5" ctrlrange="-12 12"/>
    <motor name="tau6" joint="joint6" ctrlrange="-12 12"/>
    <motor name="tau7" joint="joint7" ctrlrange="-12 12"/>
  </actuator>
</mujoco>
