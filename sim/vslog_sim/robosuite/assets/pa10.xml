<!--
  PA-10-7C-style 7-DOF arm for robosuite (vslog). Our own model, built from the public
  kinematics (Choreonoid PA10.body, OpenRAVE pa10.kinbody.xml): joint axes alternate
  z/x/z/x/z/x/z (S1 S2 S3 E1 E2 W1 W2); S2 is 0.315 m above the base, the upper arm is
  0.45 m (S2 -> E1), the forearm 0.50 m (E1 -> W1), the flange 0.08 m past W1.
  Zero configuration: the arm stands straight up. The link frames are turned 90 deg about
  the base z axis so that the x joints (S2, E1, W1) turn about the base +y axis: positive
  angles lean the arm toward +x, where robosuite puts the workspace.
  Inertials: solid cylinders of the link masses (PA-10 data), see docs/simulation.md.
  Torque limits (ctrlrange) are our estimates for a PA-10-sized arm (not from a datasheet).
-->
<mujoco model="pa10">
  <compiler angle="radian"/>
  <actuator>
    <motor ctrllimited="true" ctrlrange="-232 232" joint="S1" name="torq_S1"/>
    <motor ctrllimited="true" ctrlrange="-232 232" joint="S2" name="torq_S2"/>
    <motor ctrllimited="true" ctrlrange="-100 100" joint="S3" name="torq_S3"/>
    <motor ctrllimited="true" ctrlrange="-100 100" joint="E1" name="torq_E1"/>
    <motor ctrllimited="true" ctrlrange="-30 30" joint="E2" name="torq_E2"/>
    <motor ctrllimited="true" ctrlrange="-30 30" joint="W1" name="torq_W1"/>
    <motor ctrllimited="true" ctrlrange="-30 30" joint="W2" name="torq_W2"/>
  </actuator>
  <contact>
    <!-- Neighbours across a hub overlap at the joint housings: not a real collision. -->
    <exclude body1="link1" body2="link3"/>
    <exclude body1="link2" body2="link4"/>
    <exclude body1="link3" body2="link5"/>
    <exclude body1="link4" body2="link6"/>
    <exclude body1="link5" body2="link7"/>
  </contact>
  <worldbody>
    <body name="base" pos="0 0 0">
      <camera mode="fixed" name="robotview" pos="2.2 0 1.0" quat="0.5 0.5 0.5 0.5"/>
      <inertial diaginertia="0 0 0" mass="0" pos="0 0 0"/>
      <!-- robosuite needs this site on a body that does not move -->
      <site name="right_center" pos="0 0 0" size="0.01" rgba="1 0.3 0.3 1" group="2"/>
      <body name="fixed_base_link" pos="0 0 0" quat="0.70710678 0 0 0.70710678">
        <inertial pos="0 0 0.03" mass="5.0" diaginertia="0.017 0.017 0.030"/>
        <geom name="base_vis" type="cylinder" pos="0 0 0.03" size="0.11 0.03" contype="0" conaffinity="0" group="1" rgba="0.22 0.26 0.34 1"/>
        <geom name="base_col" type="cylinder" pos="0 0 0.03" size="0.11 0.03" group="0" rgba="0.22 0.26 0.34 1"/>
        <body name="link1" pos="0 0 0">
          <inertial pos="0 0 0.17" mass="9.78" diaginertia="0.05711 0.05711 0.03533"/>
          <joint name="S1" axis="0 0 1" limited="true" range="-3.08923 3.08923" damping="1.0" armature="1.0"/>
          <geom name="link1_vis" type="cylinder" pos="0 0 0.17" size="0.085 0.11" contype="0" conaffinity="0" group="1" rgba="0.88 0.88 0.85 1"/>
          <geom name="link1_col" type="cylinder" pos="0 0 0.17" size="0.085 0.11" group="0" rgba="0.88 0.88 0.85 1"/>
          <body name="link2" pos="0 0 0.315">
            <inertial pos="0 0 0.0261" mass="8.41" diaginertia="0.03548 0.04128 0.03036"/>
            <joint name="S2" axis="1 0 0" limited="true" range="-1.64061 1.64061" damping="1.0" armature="1.0"/>
            <geom name="link2_hub_vis" type="cylinder" quat="0.70710678 0 0.70710678 0" size="0.08 0.09" contype="0" conaffinity="0" group="1" rgba="0.22 0.26 0.34 1"/>
            <geom name="link2_vis" type="cylinder" pos="0 0 0.07" size="0.07 0.07" contype="0" conaffinity="0" group="1" rgba="0.88 0.88 0.85 1"/>
            <geom name="link2_col" type="cylinder" quat="0.70710678 0 0.70710678 0" size="0.08 0.09" group="0" rgba="0.22 0.26 0.34 1"/>
            <body name="link3" pos="0 0 0.13">
              <inertial pos="0 0 0.15" mass="3.52" diaginertia="0.03012 0.03012 0.00744"/>
              <joint name="S3" axis="0 0 1" limited="true" range="-3.03687 3.03687" damping="0.5" armature="0.5"/>
              <geom name="link3_vis" type="capsule" fromto="0 0 0 0 0 0.30" size="0.065" contype="0" conaffinity="0" group="1" rgba="0.88 0.88 0.85 1"/>
              <geom name="link3_col" type="capsule" fromto="0 0 0.02 0 0 0.26" size="0.06" group="0" rgba="0.88 0.88 0.85 1"/>
              <body name="link4" pos="0 0 0.32">
                <inertial pos="0 0 0.0285" mass="4.31" diaginertia="0.01580 0.01746 0.01108"/>
                <joint name="E1" axis="1 0 0" limited="true" range="-2.39110 2.39110" damping="0.5" armature="0.5"/>
                <geom name="link4_hub_vis" type="cylinder" quat="0.70710678 0 0.70710678 0" size="0.07 0.075" contype="0" conaffinity="0" group="1" rgba="0.22 0.26 0.34 1"/>
                <geom name="link4_vis" type="cylinder" pos="0 0 0.07" size="0.06 0.07" contype="0" conaffinity="0" group="1" rgba="0.88 0.88 0.85 1"/>
                <geom name="link4_col" type="cylinder" quat="0.70710678 0 0.70710678 0" size="0.07 0.075" group="0" rgba="0.22 0.26 0.34 1"/>
                <body name="link5" pos="0 0 0.14">
                  <inertial pos="0 0 0.17" mass="3.45" diaginertia="0.03205 0.03205 0.00522"/>
                  <joint name="E2" axis="0 0 1" limited="true" range="-4.45059 4.45059" damping="0.2" armature="0.15"/>
                  <geom name="link5_vis" type="capsule" fromto="0 0 0 0 0 0.32" size="0.055" contype="0" conaffinity="0" group="1" rgba="0.88 0.88 0.85 1"/>
                  <geom name="link5_col" type="capsule" fromto="0 0 0.02 0 0 0.28" size="0.05" group="0" rgba="0.88 0.88 0.85 1"/>
                  <body name="link6" pos="0 0 0.36">
                    <inertial pos="0 0 0.0077" mass="1.46" diaginertia="0.00220 0.00269 0.00259"/>
                    <joint name="W1" axis="1 0 0" limited="true" range="-2.87979 2.87979" damping="0.2" armature="0.15"/>
                    <geom name="link6_hub_vis" type="cylinder" quat="0.70710678 0 0.70710678 0" size="0.055 0.06" contype="0" conaffinity="0" group="1" rgba="0.22 0.26 0.34 1"/>
                    <geom name="link6_vis" type="cylinder" pos="0 0 0.03" size="0.05 0.025" contype="0" conaffinity="0" group="1" rgba="0.88 0.88 0.85 1"/>
                    <geom name="link6_col" type="cylinder" quat="0.70710678 0 0.70710678 0" size="0.055 0.06" group="0" rgba="0.22 0.26 0.34 1"/>
                    <body name="link7" pos="0 0 0">
                      <inertial pos="0 0 0.05" mass="0.24" diaginertia="0.00019 0.00019 0.00024"/>
                      <joint name="W2" axis="0 0 1" limited="true" range="-4.45059 4.45059" damping="0.2" armature="0.15"/>
                      <geom name="link7_vis" type="cylinder" pos="0 0 0.065" size="0.045 0.015" contype="0" conaffinity="0" group="1" rgba="0.22 0.26 0.34 1"/>
                      <geom name="link7_col" type="cylinder" pos="0 0 0.065" size="0.045 0.015" group="0" rgba="0.22 0.26 0.34 1"/>
                      <!-- the tool flange, 0.08 m past W1: grippers and the stereo rig attach here -->
                      <body name="right_hand" pos="0 0 0.08">
                        <site name="flange" pos="0 0 0" size="0.005" rgba="0 0 1 1" group="2"/>
                      </body>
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
</mujoco>
