<?xml version="1.0"?>
<!--
  Hexacopter with a 2-DoF arm (the aerial manipulator of thesis 2.3.1, Fig. 2.2b).
  Frame: base_link origin at the geometric centre of the fuselage, x forward, y left, z up.
  Six rotors in a "+" layout at 60 degree spacing, rotor 0 on +x, rotor discs 0.05 m above the
  fuselage centre. Thrust is not modelled by a joint: the simulator applies each rotor's force as an
  external force at the rotor's position (see sim.hexacopter).
  The arm hangs below the fuselage; both joints pitch about the body y axis, so the arm moves in
  the body x-z plane (the plane of the carried bar). Joint efforts follow the MX-106 / MX-28 servos.
  The gripper sits on an unpowered roll bearing (wrist_roll_joint, about body x).
  Total mass 2.26 kg.
-->
<robot name="hexacopter_arm">
  <!-- Physical constants read by sim.properties (ElementTree), the single source of truth.
       kf: rotor thrust coefficient, thrust = kf * omega^2 [N/(rad/s)^2];
       km: rotor drag-torque coefficient, torque = km * omega^2 [N m/(rad/s)^2];
       spin_directions: +1 = rotor turns counter-clockwise seen from above (+z), so its reaction
       torque on the body is -km/kf * thrust about body z. -->
  <properties rotor_count="6" arm_m="0.35" kf="1.0e-5" km="1.6e-7"
              max_thrust_per_rotor_n="10.0" rotor_radius_m="0.12"
              spin_directions="1 -1 1 -1 1 -1" max_tilt_rad="0.6"/>

  <material name="grey"><color rgba="0.4 0.4 0.4 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="red"><color rgba="0.8 0.1 0.1 0.7"/></material>
  <material name="blue"><color rgba="0.1 0.2 0.8 0.7"/></material>
  <material name="orange"><color rgba="1.0 0.5 0.0 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.012" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.02"/>
    </inertial>
    <visual name="fuselage">
      <geometry><box size="0.2 0.2 0.08"/></geometry>
      <material name="dark"/>
    </visual>
    <visual name="arm_tube_0">
      <origin xyz="0.175000 0.000000 0" rpy="0 0 0.000000"/>
      <geometry><box size="0.350 0.025 0.02"/></geometry>
      <material name="grey"/>
    </visual>
    <visual name="arm_tube_1">
      <origin xyz="0.087500 0.151554 0" rpy="0 0 1.047198"/>
      <geometry><box size="0.350 0.025 0.02"/></geometry>
      <material name="grey"/>
    </visual>
    <visual name="arm_tube_2">
      <origin xyz="-0.087500 0.151554 0" rpy="0 0 2.094395"/>
      <geometry><box size="0.350 0.025 0.02"/></geometry>
      <material name="grey"/>
    </visual>
    <visual name="arm_tube_3">
      <origin xyz="-0.175000 0.000000 0" rpy="0 0 3.141593"/>
      <geometry><box size="0.350 0.025 0.02"/></geometry>
      <material name="grey"/>
    </visual>
    <visual name="arm_tube_4">
      <origin xyz="-0.087500 -0.151554 0" rpy="0 0 4.188790"/>
      <geometry><box size="0.350 0.025 0.02"/></geometry>
      <material name="grey"/>
    </visual>
    <visual name="arm_tube_5">
      <origin xyz="0.087500 -0.151554 0" rpy="0 0 5.235988"/>
      <geometry><box size="0.350 0.025 0.02"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <geometry><box size="0.2 0.2 0.08"/></geometry>
    </collision>
  </link>

  <link name="rotor_0">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="2.9e-4" ixy="0" ixz="0" iyy="2.9e-4" iyz="0" izz="5.8e-4"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.12" length="0.01"/></geometry>
      <material name="red"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.12" length="0.01"/></geometry>
    </collision>
  </link>
  <joint name="rotor_joint_0" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_0"/>
    <origin xyz="0.350000 0.000000 0.05" rpy="0 0 0"/>
  </joint>
  <link name="rotor_1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="2.9e-4" ixy="0" ixz="0" iyy="2.9e-4" iyz="0" izz="5.8e-4"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.12" length="0.01"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.12" length="0.01"/></geometry>
    </collision>
  </link>
  <joint name="rotor_joint_1" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_1"/>
    <origin xyz="0.175000 0.303109 0.05" rpy="0 0 0"/>
  </joint>
  <link name="rotor_2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="2.9e-4" ixy="0" ixz="0" iyy="2.9e-4" iyz="0" izz="5.8e-4"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.12" length="0.01"/></geometry>
      <material name="red"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.12" length="0.01"/></geometry>
    </collision>
  </link>
  <joint name="rotor_joint_2" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_2"/>
    <origin xyz="-0.175000 0.303109 0.05" rpy="0 0 0"/>
  </joint>
  <link name="rotor_3">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="2.9e-4" ixy="0" ixz="0" iyy="2.9e-4" iyz="0" izz="5.8e-4"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.12" length="0.01"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.12" length="0.01"/></geometry>
    </collision>
  </link>
  <joint name="rotor_joint_3" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_3"/>
    <origin xyz="-0.350000 0.000000 0.05" rpy="0 0 0"/>
  </joint>
  <link name="rotor_4">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="2.9e-4" ixy="0" ixz="0" iyy="2.9e-4" iyz="0" izz="5.8e-4"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.12" length="0.01"/></geometry>
      <material name="red"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.12" length="0.01"/></geometry>
    </collision>
  </link>
  <joint name="rotor_joint_4" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_4"/>
    <origin xyz="-0.175000 -0.303109 0.05" rpy="0 0 0"/>
  </joint>
  <link name="rotor_5">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="2.9e-4" ixy="0" ixz="0" iyy="2.9e-4" iyz="0" izz="5.8e-4"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.12" length="0.01"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.12" length="0.01"/></geometry>
    </collision>
  </link>
  <joint name="rotor_joint_5" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_5"/>
    <origin xyz="0.175000 -0.303109 0.05" rpy="0 0 0"/>
  </joint>

  <link name="arm_link_1">
    <inertial>
      <origin xyz="0 0 -0.125" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="7.9e-4" ixy="0" ixz="0" iyy="7.9e-4" iyz="0" izz="1.7e-5"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.015" length="0.25"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.015" length="0.25"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="arm_link_1"/>
    <origin xyz="0 0 -0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5708" upper="1.5708" effort="8.4" velocity="4.7"/>
  </joint>

  <link name="arm_link_2">
    <inertial>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="2.7e-4" ixy="0" ixz="0" iyy="2.7e-4" iyz="0" izz="5.8e-6"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.2"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_2" type="revolute">
    <parent link="arm_link_1"/>
    <child link="arm_link_2"/>
    <origin xyz="0 0 -0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="2.5" velocity="5.8"/>
  </joint>

  <!-- Gripper: its link frame origin is the grasp point (the tip of the arm). -->
  <link name="end_effector">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.25e-5" ixy="0" ixz="0" iyy="1.25e-5" iyz="0" izz="1.25e-5"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.025"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <geometry><sphere radius="0.025"/></geometry>
    </collision>
  </link>
  <!-- Unpowered roll bearing at the gripper (about body x, the direction of a held bar): two
       vehicles holding one bar must roll differently to turn it (they accelerate in opposite
       directions), which a rigid wrist would forbid. -->
  <joint name="wrist_roll_joint" type="revolute">
    <parent link="arm_link_2"/>
    <child link="end_effector"/>
    <origin xyz="0 0 -0.2" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.0" upper="1.0" effort="0.0" velocity="10.0"/>
  </joint>
</robot>
