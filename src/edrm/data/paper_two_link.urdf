<?xml version="1.0"?>
<!--
  The paper's planar two-link arm (section 4, eq. 38-39; edrm.models.TwoLinkPlanarArm) as a URDF.

  Joint 1 turns about z at the origin, joint 2 about z at the end of link 1; link lengths l1 = 0.4318 m and
  l2 = 0.6491 m (the PUMA 560's links 2 and 3); point masses m1 = 3 kg and m2 = 1 kg at the distal ends of the
  links (inertial origins at the link ends, rotational inertia zero). The frame `tip` is the end of link 2
  (a massless link on a fixed joint, merged into link 2 by the parser). At q = 0 the arm lies along +x; it moves
  in the x-y plane. Gravity is not part of a URDF: the paper's is (0, -9.81, 0) m/s^2, set by the scenario.
  The limits (+/- 2 pi rad, effort and velocity) are generous placeholders: edrm's dynamics ignore limits.
-->
<robot name="paper_two_link">
  <link name="base"/>

  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.4318 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.4318 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.6491 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>

  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0.6491 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tip"/>
</robot>
