<?xml version="1.0"?>
<!-- Two-link planar pusher: both joints turn about the vertical axis, so the arm moves in a
     horizontal plane at the height of its base frame. Meshes have their origin at the joint. -->
<robot name="planar_pusher">
  <material name="grey"><color rgba="0.5 0.5 0.55 1"/></material>
  <material name="orange"><color rgba="1.0 0.5 0.1 1"/></material>

  <link name="base_link">
    <inertial>
      <mass value="2.0"/>
      <inertia ixx="0.0035" ixy="0" ixz="0" iyy="0.0035" iyz="0" izz="0.0036"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://planar_pusher_description/meshes/base.stl"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <geometry><mesh filename="package://planar_pusher_description/meshes/base.stl"/></geometry>
    </collision>
  </link>

  <link name="upper_arm">
    <inertial>
      <origin xyz="0.25 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.021" iyz="0" izz="0.021"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://planar_pusher_description/meshes/upper_arm.stl"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <geometry><mesh filename="package://planar_pusher_description/meshes/upper_arm.stl"/></geometry>
    </collision>
  </link>

  <link name="forearm">
    <inertial>
      <origin xyz="0.225 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0135" iyz="0" izz="0.0135"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://planar_pusher_description/meshes/forearm.stl"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <geometry><mesh filename="package://planar_pusher_description/meshes/forearm.stl"/></geometry>
    </collision>
  </link>

  <link name="fingertip">
    <inertial>
      <mass value="0.05"/>
      <inertia ixx="0.000008" ixy="0" ixz="0" iyy="0.000008" iyz="0" izz="0.000008"/>
    </inertial>
    <visual>
      <geometry><mesh filename="package://planar_pusher_description/meshes/fingertip.obj"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <geometry><mesh filename="package://planar_pusher_description/meshes/fingertip.obj"/></geometry>
    </collision>
  </link>

  <joint name="shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="upper_arm"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="10" velocity="4"/>
    <dynamics damping="0.1"/>
  </joint>

  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.5 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="4"/>
    <dynamics damping="0.1"/>
  </joint>

  <joint name="fingertip_joint" type="fixed">
    <parent link="forearm"/>
    <child link="fingertip"/>
    <origin xyz="0.47 0 0"/>
  </joint>
</robot>
