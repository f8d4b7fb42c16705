<?xml version="1.0"?>
<!--
  Pioneer-3-DX-sized differential-drive base with a 4-DoF arm (OpenMANIPULATOR-X-like), the ground
  mobile manipulator of thesis 2.3.2 (Fig. 2.2a).
  Frame: base_link origin on the ground, below the midpoint of the drive-wheel axle; x forward,
  y left, z up. Footprint 0.45 m x 0.38 m (wheels included), top plate at 0.237 m.
  Two driven wheels (radius 0.0975 m, 0.33 m apart) and a frictionless rear ball caster.
  Arm on the middle of the top plate: joint 1 yaws about z, joints 2-4 pitch about y
  (positive joint 2 tilts the arm forward, positive joints 3-4 bend it down). In the zero pose
  link 2 points up and links 3-4 point forward. Joint efforts follow the XM430 servos.
  Total mass 10.51 kg.
-->
<robot name="pioneer_arm">
  <!-- Physical constants read by sim.properties (ElementTree), the single source of truth.
       Speeds are the limits the base controller clips commands to (P3-DX: 1.2 m/s, 300 deg/s). -->
  <properties wheel_radius_m="0.0975" axle_length_m="0.33"
              footprint_length_m="0.45" footprint_width_m="0.38"
              max_linear_speed_mps="1.2" max_angular_speed_radps="5.236"/>

  <material name="red"><color rgba="0.75 0.1 0.1 1"/></material>
  <material name="black"><color rgba="0.1 0.1 0.1 1"/></material>
  <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
  <material name="white"><color rgba="0.9 0.9 0.9 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="-0.05 0 0.15" rpy="0 0 0"/>
      <mass value="9.0"/>
      <inertia ixx="0.1326" ixy="0" ixz="0" iyy="0.1762" iyz="0" izz="0.2602"/>
    </inertial>
    <visual name="chassis">
      <origin xyz="-0.045 0 0.145" rpy="0 0 0"/>
      <geometry><box size="0.45 0.26 0.16"/></geometry>
      <material name="red"/>
    </visual>
    <visual name="top_plate">
      <origin xyz="-0.045 0 0.231" rpy="0 0 0"/>
      <geometry><box size="0.45 0.38 0.012"/></geometry>
      <material name="black"/>
    </visual>
    <collision name="chassis">
      <origin xyz="-0.045 0 0.145" rpy="0 0 0"/>
      <geometry><box size="0.45 0.26 0.16"/></geometry>
    </collision>
    <collision name="top_plate">
      <origin xyz="-0.045 0 0.231" rpy="0 0 0"/>
      <geometry><box size="0.45 0.38 0.012"/></geometry>
    </collision>
  </link>

  <link name="left_wheel">
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.0"/>
      <spinning_friction value="0.0"/>
    </contact>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00128" ixy="0" ixz="0" iyy="0.00238" iyz="0" izz="0.00128"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.0975" length="0.047"/></geometry>
      <material name="black"/>
    </visual>
    <!-- A flat tyre touches the ground at both edges; a thin collision disc keeps the contact
         on the wheel's mid-plane, so the effective track stays the axle length. -->
    <collision>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.0975" length="0.01"/></geometry>
    </collision>
  </link>
  <joint name="left_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="left_wheel"/>
    <origin xyz="0 0.165 0.0975" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="5.0" velocity="12.3"/>
  </joint>

  <link name="right_wheel">
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.0"/>
      <spinning_friction value="0.0"/>
    </contact>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00128" ixy="0" ixz="0" iyy="0.00238" iyz="0" izz="0.00128"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.0975" length="0.047"/></geometry>
      <material name="black"/>
    </visual>
    <!-- A flat tyre touches the ground at both edges; a thin collision disc keeps the contact
         on the wheel's mid-plane, so the effective track stays the axle length. -->
    <collision>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.0975" length="0.01"/></geometry>
    </collision>
  </link>
  <joint name="right_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="right_wheel"/>
    <origin xyz="0 -0.165 0.0975" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="5.0" velocity="12.3"/>
  </joint>

  <!-- The caster swivels freely on the real robot; a frictionless ball carries its load without
       resisting turns, which is all the base model needs. -->
  <link name="caster">
    <contact>
      <lateral_friction value="0.0"/>
      <rolling_friction value="0.0"/>
      <spinning_friction value="0.0"/>
    </contact>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="4.2e-5" ixy="0" ixz="0" iyy="4.2e-5" iyz="0" izz="4.2e-5"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.0325"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <geometry><sphere radius="0.0325"/></geometry>
    </collision>
  </link>
  <joint name="caster_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster"/>
    <origin xyz="-0.2 0 0.0325" rpy="0 0 0"/>
  </joint>

  <link name="arm_link_1">
    <inertial>
      <origin xyz="0 0 0.0385" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="6.5e-5" ixy="0" ixz="0" iyy="6.5e-5" iyz="0" izz="3.1e-5"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0385" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.077"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0385" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.077"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="arm_link_1"/>
    <origin xyz="-0.045 0 0.237" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="4.1" velocity="4.8"/>
  </joint>

  <link name="arm_link_2">
    <inertial>
      <origin xyz="0 0 0.065" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1.5e-4" ixy="0" ixz="0" iyy="1.5e-4" iyz="0" izz="1.0e-5"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.065" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.13"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.065" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.13"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_2" type="revolute">
    <parent link="arm_link_1"/>
    <child link="arm_link_2"/>
    <origin xyz="0 0 0.077" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="1.6" effort="4.1" velocity="4.8"/>
  </joint>

  <link name="arm_link_3">
    <inertial>
      <origin xyz="0.062 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1.0e-5" ixy="0" ixz="0" iyy="1.4e-4" iyz="0" izz="1.4e-4"/>
    </inertial>
    <visual>
      <origin xyz="0.062 0 0" rpy="0 0 0"/>
      <geometry><box size="0.124 0.03 0.03"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0.062 0 0" rpy="0 0 0"/>
      <geometry><box size="0.124 0.03 0.03"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_3" type="revolute">
    <parent link="arm_link_2"/>
    <child link="arm_link_3"/>
    <origin xyz="0 0 0.13" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.6" upper="1.5" effort="4.1" velocity="4.8"/>
  </joint>

  <link name="arm_link_4">
    <inertial>
      <origin xyz="0.063 0 0" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="8.0e-6" ixy="0" ixz="0" iyy="1.1e-4" iyz="0" izz="1.1e-4"/>
    </inertial>
    <visual>
      <origin xyz="0.063 0 0" rpy="0 0 0"/>
      <geometry><box size="0.126 0.03 0.03"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0.063 0 0" rpy="0 0 0"/>
      <geometry><box size="0.126 0.03 0.03"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_4" type="revolute">
    <parent link="arm_link_3"/>
    <child link="arm_link_4"/>
    <origin xyz="0.124 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="2.0" effort="4.1" velocity="4.8"/>
  </joint>

  <!-- Gripper: its link frame origin is the grasp point (the tip of the arm). -->
  <link name="end_effector">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="4.8e-6" ixy="0" ixz="0" iyy="4.8e-6" iyz="0" izz="4.8e-6"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.02"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <geometry><sphere radius="0.02"/></geometry>
    </collision>
  </link>
  <joint name="end_effector_joint" type="fixed">
    <parent link="arm_link_4"/>
    <child link="end_effector"/>
    <origin xyz="0.126 0 0" rpy="0 0 0"/>
  </joint>
</robot>
