<?xml version="1.0"?>
<!-- A planar pusher and a box (hydroilqr robustness suite). The pusher is a rigid sphere
     (r = 0.04 m) on two actuated prismatic joints (x, y); the box (0.2 x 0.2 x 0.1 m, 0.5 kg) is
     compliant hydroelastic (1e6 Pa) and slides on unactuated x, y and yaw joints whose damping
     stands in for floor friction. Both sit at mid-height z = 0.05 m over the welded "table"
     frame; gravity acts along the joints' normal, so only contact moves the box. -->
<robot name="pusher_box" xmlns:drake="http://drake.mit.edu">
  <link name="table"/>

  <link name="pusher_carriage">
    <inertial><mass value="0.1"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
  <link name="pusher">
    <inertial><mass value="1.0"/>
      <inertia ixx="6.4e-4" ixy="0" ixz="0" iyy="6.4e-4" iyz="0" izz="6.4e-4"/></inertial>
    <visual><geometry><sphere radius="0.04"/></geometry></visual>
    <collision name="pusher_tip"><geometry><sphere radius="0.04"/></geometry>
      <drake:proximity_properties>
        <drake:rigid_hydroelastic/>
        <drake:mesh_resolution_hint value="0.04"/>
        <drake:hunt_crossley_dissipation value="1.0"/>
        <drake:mu_dynamic value="0.3"/><drake:mu_static value="0.3"/>
      </drake:proximity_properties></collision>
  </link>
  <joint name="pusher_x" type="prismatic"><parent link="table"/><child link="pusher_carriage"/>
    <origin xyz="0 0 0.05"/><axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" effort="30" velocity="5"/></joint>
  <joint name="pusher_y" type="prismatic"><parent link="pusher_carriage"/><child link="pusher"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="30" velocity="5"/></joint>

  <link name="box_x_carriage">
    <inertial><mass value="0.01"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  </link>
  <link name="box_y_carriage">
    <inertial><mass value="0.01"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  </link>
  <link name="box">
    <inertial><mass value="0.5"/>
      <inertia ixx="2.08e-3" ixy="0" ixz="0" iyy="2.08e-3" iyz="0" izz="3.33e-3"/></inertial>
    <visual><geometry><box size="0.2 0.2 0.1"/></geometry></visual>
    <collision name="box"><geometry><box size="0.2 0.2 0.1"/></geometry>
      <drake:proximity_properties>
        <drake:compliant_hydroelastic/>
        <drake:hydroelastic_modulus value="1e6"/>
        <drake:mesh_resolution_hint value="0.1"/>
        <drake:hunt_crossley_dissipation value="1.0"/>
        <drake:mu_dynamic value="0.3"/><drake:mu_static value="0.3"/>
      </drake:proximity_properties></collision>
  </link>
  <joint name="box_x" type="prismatic"><parent link="table"/><child link="box_x_carriage"/>
    <origin xyz="0 0 0.05"/><axis xyz="1 0 0"/>
    <limit lower="-2" upper="2"/><dynamics damping="2.0"/></joint>
  <joint name="box_y" type="prismatic"><parent link="box_x_carriage"/><child link="box_y_carriage"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2"/><dynamics damping="2.0"/></joint>
  <joint name="box_yaw" type="continuous"><parent link="box_y_carriage"/><child link="box"/>
    <axis xyz="0 0 1"/><dynamics damping="0.05"/></joint>

  <transmission name="pusher_x_tx"><type>transmission_interface/SimpleTransmission</type>
    <joint name="pusher_x">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="pusher_x_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="pusher_y_tx"><type>transmission_interface/SimpleTransmission</type>
    <joint name="pusher_y">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="pusher_y_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
