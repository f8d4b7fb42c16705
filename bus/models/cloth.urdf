<?xml version="1.0"?>
<!--
  The cloth of the hang-dry mission (thesis 6.2) as a strip of 10 plates 0.1 m long, 0.4 m wide
  and 0.01 m thick, joined by hinges about the strip's width axis (y): it folds and drapes over a
  bar but cannot stretch, so its length between the grasp points is a hard limit.
  Grasp points: the middle of the free edges, the segment_0 frame origin (x = 0) and
  x = 0.1 m in the segment_9 frame. Rest length between them: 1.0 m.
  Frame: base_link = segment_0, x along the strip, y across it.
-->
<robot name="cloth">
  <!-- Constants read by sim.properties (ElementTree). fold_friction_nm: friction torque of
       each hinge; air_damping_per_s: linear and angular velocity damping of the strip (a cloth
       is mostly air drag), which stops a draped cloth from rocking on its bar. -->
  <properties rest_length_m="1.0" segment_count="10" segment_length_m="0.1"
              width_m="0.4" thickness_m="0.01" fold_friction_nm="0.01"
              air_damping_per_s="1.0"/>

  <material name="pink"><color rgba="0.95 0.45 0.6 1"/></material>
  <material name="white"><color rgba="0.95 0.9 0.9 1"/></material>

  <link name="segment_0">
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.001"/>
      <spinning_friction value="0.001"/>
    </contact>
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.668e-04" ixy="0" ixz="0" iyy="1.683e-05" iyz="0" izz="2.833e-04"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.4 0.01"/></geometry>
      <material name="pink"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.098 0.4 0.01"/></geometry>
    </collision>
  </link>
  <joint name="fold_1" type="revolute">
    <parent link="segment_0"/>
    <child link="segment_1"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="0.0" velocity="50.0"/>
  </joint>
  <link name="segment_1">
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.001"/>
      <spinning_friction value="0.001"/>
    </contact>
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.668e-04" ixy="0" ixz="0" iyy="1.683e-05" iyz="0" izz="2.833e-04"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.4 0.01"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.098 0.4 0.01"/></geometry>
    </collision>
  </link>
  <joint name="fold_2" type="revolute">
    <parent link="segment_1"/>
    <child link="segment_2"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="0.0" velocity="50.0"/>
  </joint>
  <link name="segment_2">
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.001"/>
      <spinning_friction value="0.001"/>
    </contact>
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.668e-04" ixy="0" ixz="0" iyy="1.683e-05" iyz="0" izz="2.833e-04"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.4 0.01"/></geometry>
      <material name="pink"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.098 0.4 0.01"/></geometry>
    </collision>
  </link>
  <joint name="fold_3" type="revolute">
    <parent link="segment_2"/>
    <child link="segment_3"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="0.0" velocity="50.0"/>
  </joint>
  <link name="segment_3">
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.001"/>
      <spinning_friction value="0.001"/>
    </contact>
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.668e-04" ixy="0" ixz="0" iyy="1.683e-05" iyz="0" izz="2.833e-04"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.4 0.01"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.098 0.4 0.01"/></geometry>
    </collision>
  </link>
  <joint name="fold_4" type="revolute">
    <parent link="segment_3"/>
    <child link="segment_4"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="0.0" velocity="50.0"/>
  </joint>
  <link name="segment_4">
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.001"/>
      <spinning_friction value="0.001"/>
    </contact>
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.668e-04" ixy="0" ixz="0" iyy="1.683e-05" iyz="0" izz="2.833e-04"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.4 0.01"/></geometry>
      <material name="pink"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.098 0.4 0.01"/></geometry>
    </collision>
  </link>
  <joint name="fold_5" type="revolute">
    <parent link="segment_4"/>
    <child link="segment_5"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="0.0" velocity="50.0"/>
  </joint>
  <link name="segment_5">
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.001"/>
      <spinning_friction value="0.001"/>
    </contact>
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.668e-04" ixy="0" ixz="0" iyy="1.683e-05" iyz="0" izz="2.833e-04"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.4 0.01"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.098 0.4 0.01"/></geometry>
    </collision>
  </link>
  <joint name="fold_6" type="revolute">
    <parent link="segment_5"/>
    <child link="segment_6"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="0.0" velocity="50.0"/>
  </joint>
  <link name="segment_6">
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.001"/>
      <spinning_friction value="0.001"/>
    </contact>
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.668e-04" ixy="0" ixz="0" iyy="1.683e-05" iyz="0" izz="2.833e-04"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.4 0.01"/></geometry>
      <material name="pink"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.098 0.4 0.01"/></geometry>
    </collision>
  </link>
  <joint name="fold_7" type="revolute">
    <parent link="segment_6"/>
    <child link="segment_7"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="0.0" velocity="50.0"/>
  </joint>
  <link name="segment_7">
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.001"/>
      <spinning_friction value="0.001"/>
    </contact>
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.668e-04" ixy="0" ixz="0" iyy="1.683e-05" iyz="0" izz="2.833e-04"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.4 0.01"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.098 0.4 0.01"/></geometry>
    </collision>
  </link>
  <joint name="fold_8" type="revolute">
    <parent link="segment_7"/>
    <child link="segment_8"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="0.0" velocity="50.0"/>
  </joint>
  <link name="segment_8">
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.001"/>
      <spinning_friction value="0.001"/>
    </contact>
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.668e-04" ixy="0" ixz="0" iyy="1.683e-05" iyz="0" izz="2.833e-04"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.4 0.01"/></geometry>
      <material name="pink"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.098 0.4 0.01"/></geometry>
    </collision>
  </link>
  <joint name="fold_9" type="revolute">
    <parent link="segment_8"/>
    <child link="segment_9"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="0.0" velocity="50.0"/>
  </joint>
  <link name="segment_9">
    <contact>
      <lateral_friction value="1.0"/>
      <rolling_friction value="0.001"/>
      <spinning_friction value="0.001"/>
    </contact>
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.668e-04" ixy="0" ixz="0" iyy="1.683e-05" iyz="0" izz="2.833e-04"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.4 0.01"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.098 0.4 0.01"/></geometry>
    </collision>
  </link>
</robot>
