<?xml version="1.0"?>
<!-- Three-joint arm in the x-z plane: every joint turns about y (positive q lowers the link
     ahead of it). Meshes have their origin at the joint. With transmissions, as vendors ship
     arms for ros2_control; no simulator-specific tags. -->
<robot name="reacher3">
  <material name="blue"><color rgba="0.2 0.35 0.7 1"/></material>

  <link name="base_link">
    <inertial>
      <mass value="3.0"/>
      <inertia ixx="0.0075" ixy="0" ixz="0" iyy="0.0075" iyz="0" izz="0.0096"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://reacher3_description/meshes/base_link.stl"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <geometry><mesh filename="package://reacher3_description/meshes/base_link.stl"/></geometry>
    </collision>
  </link>

  <link name="link1">
    <inertial>
      <origin xyz="0.2 0 0"/>
      <mass value="0.9"/>
      <inertia ixx="0.00045" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.012"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://reacher3_description/meshes/link1.stl"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <geometry><mesh filename="package://reacher3_description/meshes/link1.stl"/></geometry>
    </collision>
  </link>

  <link name="link2">
    <inertial>
      <origin xyz="0.175 0 0"/>
      <mass value="0.7"/>
      <inertia ixx="0.00035" ixy="0" ixz="0" iyy="0.00714583" iyz="0" izz="0.00714583"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://reacher3_description/meshes/link2.stl"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <geometry><mesh filename="package://reacher3_description/meshes/link2.stl"/></geometry>
    </collision>
  </link>

  <link name="link3">
    <inertial>
      <origin xyz="0.075 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.00015" ixy="0" ixz="0" iyy="0.0005625" iyz="0" izz="0.0005625"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://reacher3_description/meshes/link3.stl"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <geometry><mesh filename="package://reacher3_description/meshes/link3.stl"/></geometry>
    </collision>
  </link>

  <link name="gripper">
    <inertial>
      <mass value="0.1"/>
      <inertia ixx="0.00003" ixy="0" ixz="0" iyy="0.00001" iyz="0" izz="0.00004"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://reacher3_description/meshes/gripper.stl"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <geometry><mesh filename="package://reacher3_description/meshes/gripper.stl"/></geometry>
    </collision>
  </link>

  <link name="end_effector"/>

  <joint name="shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.05"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.8" upper="2.8" effort="30" velocity="3"/>
    <dynamics damping="0.2"/>
  </joint>

  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.4 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.8" upper="2.8" effort="20" velocity="3"/>
    <dynamics damping="0.2"/>
  </joint>

  <joint name="wrist" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.35 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.8" upper="2.8" effort="10" velocity="3"/>
    <dynamics damping="0.2"/>
  </joint>

  <joint name="gripper_mount" type="fixed">
    <parent link="link3"/>
    <child link="gripper"/>
    <origin xyz="0.165 0 0"/>
  </joint>

  <!-- The gripper block's outer face centre: where a task-space cost would act. -->
  <joint name="end_effector_mount" type="fixed">
    <parent link="gripper"/>
    <child link="end_effector"/>
    <origin xyz="0.015 0 0"/>
  </joint>

  <transmission name="shoulder_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="shoulder_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>

  <transmission name="elbow_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="elbow_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>

  <transmission name="wrist_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="wrist">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="wrist_motor">
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>

</robot>
