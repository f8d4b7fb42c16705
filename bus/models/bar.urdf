<?xml version="1.0"?>
<!--
  The rigid bar carried by the two aerial manipulators (thesis 3.3.2, 6.1): a tube of radius
  0.05 m along its x axis, 1.6 m long, grasped at x = -0.75 m and x = +0.75 m (1.5 m apart).
  Frame: base_link origin at the bar centre, x along the bar.
-->
<robot name="bar">
  <!-- Constants read by sim.properties (ElementTree). -->
  <properties grasp_separation_m="1.5" radius_m="0.05" length_m="1.6"/>

  <material name="yellow"><color rgba="0.95 0.8 0.1 1"/></material>

  <link name="base_link">
    <!-- A 0.4 kg carbon tube: I_xx = m r^2, I_yy = I_zz = m (6 r^2 + L^2) / 12 (thin-walled). -->
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0868" iyz="0" izz="0.0868"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.05" length="1.6"/></geometry>
      <material name="yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.05" length="1.6"/></geometry>
    </collision>
  </link>
</robot>
