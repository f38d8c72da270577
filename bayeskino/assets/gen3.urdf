<?xml version="1.0"?>
<!--
  Kinova Gen3 7-DoF (spherical wrist, no vision module) with a Robotiq 2F-85-sized tool frame.
  Written for bayeskino from the project's fact sheet (shared/specs/kinova_gen3.md):
  joint origins of section 2.1 with exact pi and pi/2, current Kinova URDF position limits
  (+-2.24 / +-2.57 / +-2.09 rad; J1/J3/J5/J7 continuous), velocity limits 1.3963 / 1.2218 rad/s,
  effort 39 / 9 N m, inertials of section 5 (no-vision bracelet), tool frame 0.120 m beyond the
  flange (section 2.2). No meshes: every link carries one collision capsule (section 6.2, the
  "tight" variant), written as a cylinder plus two end spheres named <link>_capsule / <link>_capsule_cap_a /
  <link>_capsule_cap_b (unique names, as MuJoCo wants); the gripper is the bounding capsule of the open 2F-85.
  Acceleration limits (not in URDF): 20 / 25 rad/s^2 (J1-J4 / J5-J7). Kinova publishes no
  joint acceleration limit (fact sheet section 3.2: the ROS values 1.0/10, 4.94/9.5, 8.6 are
  MoveIt / simulation configuration choices). These values admit the demonstrated bartender
  motion - its 2-4 Hz shake reaches 14 rad/s^2 in joint_4 and 11 rad/s^2 in joint_6, which the
  MoveIt "hard" set (4.94 / 9.5) would slow to below 2 Hz - and MuJoCo playback of the
  demonstrations at these accelerations stays within the URDF effort limits (peak 23 of
  39 N m). A choice, not a manufacturer figure. Read by bayeskino.kinematics from the
  bayeskino:acceleration elements below.
-->
<robot name="kinova_gen3" xmlns:bayeskino="https://bayeskino.invalid/urdf">

  <link name="base_link">
    <inertial>
      <origin xyz="-0.000648 -0.000166 0.084487" rpy="0 0 0"/>
      <mass value="1.697"/>
      <inertia ixx="0.004622" iyy="0.004495" izz="0.002079" ixy="9e-06" ixz="6e-05" iyz="9e-06"/>
    </inertial>
    <collision name="base_link_capsule">
      <origin xyz="0.0 0.0 0.0705" rpy="0.0 -0.0 0.0"/>
      <geometry><cylinder radius="0.055" length="0.141"/></geometry>
    </collision>
    <collision name="base_link_capsule_cap_a">
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
    </collision>
    <collision name="base_link_capsule_cap_b">
      <origin xyz="0.0 0.0 0.141" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
    </collision>
  </link>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="-2.3e-05 -0.010364 -0.07336" rpy="0 0 0"/>
      <mass value="1.3773"/>
      <inertia ixx="0.00457" iyy="0.004831" izz="0.001409" ixy="1e-06" ixz="2e-06" iyz="0.000448"/>
    </inertial>
    <collision name="shoulder_link_capsule">
      <origin xyz="0.0 0.004 -0.087" rpy="-3.097177438343 -0.0 0.0"/>
      <geometry><cylinder radius="0.061" length="0.090088845"/></geometry>
    </collision>
    <collision name="shoulder_link_capsule_cap_a">
      <origin xyz="0.0 0.002 -0.042" rpy="0 0 0"/>
      <geometry><sphere radius="0.061"/></geometry>
    </collision>
    <collision name="shoulder_link_capsule_cap_b">
      <origin xyz="0.0 0.006 -0.132" rpy="0 0 0"/>
      <geometry><sphere radius="0.061"/></geometry>
    </collision>
  </link>
  <joint name="joint_1" type="continuous">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0.0 0.0 0.15643" rpy="3.141592653589793 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="39" velocity="1.3963"/>
    <dynamics damping="0.1" friction="0.0"/>
    <bayeskino:acceleration value="20.0"/>
  </joint>
  <link name="half_arm_1_link">
    <inertial>
      <origin xyz="-4.4e-05 -0.09958 -0.013278" rpy="0 0 0"/>
      <mass value="1.1636"/>
      <inertia ixx="0.011088" iyy="0.001072" izz="0.011255" ixy="5e-06" ixz="0" iyz="-0.000691"/>
    </inertial>
    <collision name="half_arm_1_link_capsule">
      <origin xyz="0.0 -0.103 -0.0165" rpy="1.451177827319 -0.0 0.0"/>
      <geometry><cylinder radius="0.052" length="0.209497017"/></geometry>
    </collision>
    <collision name="half_arm_1_link_capsule_cap_a">
      <origin xyz="0.0 0.001 -0.029" rpy="0 0 0"/>
      <geometry><sphere radius="0.052"/></geometry>
    </collision>
    <collision name="half_arm_1_link_capsule_cap_b">
      <origin xyz="0.0 -0.207 -0.004" rpy="0 0 0"/>
      <geometry><sphere radius="0.052"/></geometry>
    </collision>
  </link>
  <joint name="joint_2" type="revolute">
    <parent link="shoulder_link"/>
    <child link="half_arm_1_link"/>
    <origin xyz="0.0 0.005375 -0.12838" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.24" upper="2.24" effort="39" velocity="1.3963"/>
    <dynamics damping="0.1" friction="0.0"/>
    <bayeskino:acceleration value="20.0"/>
  </joint>
  <link name="half_arm_2_link">
    <inertial>
      <origin xyz="-4.4e-05 -0.006641 -0.117892" rpy="0 0 0"/>
      <mass value="1.1636"/>
      <inertia ixx="0.010932" iyy="0.011127" izz="0.001043" ixy="0" ixz="-7e-06" iyz="0.000606"/>
    </inertial>
    <collision name="half_arm_2_link_capsule">
      <origin xyz="0.0 0.004 -0.129" rpy="-3.107897546244 -0.0 0.0"/>
      <geometry><cylinder radius="0.06" length="0.178101095"/></geometry>
    </collision>
    <collision name="half_arm_2_link_capsule_cap_a">
      <origin xyz="0.0 0.001 -0.04" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="half_arm_2_link_capsule_cap_b">
      <origin xyz="0.0 0.007 -0.218" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="joint_3" type="continuous">
    <parent link="half_arm_1_link"/>
    <child link="half_arm_2_link"/>
    <origin xyz="0.0 -0.21038 -0.006375" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="39" velocity="1.3963"/>
    <dynamics damping="0.1" friction="0.0"/>
    <bayeskino:acceleration value="20.0"/>
  </joint>
  <link name="forearm_link">
    <inertial>
      <origin xyz="-1.8e-05 -0.075478 -0.015006" rpy="0 0 0"/>
      <mass value="0.9302"/>
      <inertia ixx="0.008147" iyy="0.000631" izz="0.008316" ixy="-1e-06" ixz="0" iyz="-0.0005"/>
    </inertial>
    <collision name="forearm_link_capsule">
      <origin xyz="0.0 -0.108 -0.02" rpy="1.570796326795 -0.0 0.0"/>
      <geometry><cylinder radius="0.049" length="0.22"/></geometry>
    </collision>
    <collision name="forearm_link_capsule_cap_a">
      <origin xyz="0.0 0.002 -0.02" rpy="0 0 0"/>
      <geometry><sphere radius="0.049"/></geometry>
    </collision>
    <collision name="forearm_link_capsule_cap_b">
      <origin xyz="0.0 -0.218 -0.02" rpy="0 0 0"/>
      <geometry><sphere radius="0.049"/></geometry>
    </collision>
  </link>
  <joint name="joint_4" type="revolute">
    <parent link="half_arm_2_link"/>
    <child link="forearm_link"/>
    <origin xyz="0.0 0.006375 -0.21038" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.57" upper="2.57" effort="39" velocity="1.3963"/>
    <dynamics damping="0.1" friction="0.0"/>
    <bayeskino:acceleration value="20.0"/>
  </joint>
  <link name="spherical_wrist_1_link">
    <inertial>
      <origin xyz="1e-06 -0.009432 -0.063883" rpy="0 0 0"/>
      <mass value="0.6781"/>
      <inertia ixx="0.001596" iyy="0.001607" izz="0.000399" ixy="0" ixz="0" iyz="0.000256"/>
    </inertial>
    <collision name="spherical_wrist_1_link_capsule">
      <origin xyz="0.0 -0.0155 -0.0725" rpy="2.846151816446 -0.0 0.0"/>
      <geometry><cylinder radius="0.053" length="0.072124892"/></geometry>
    </collision>
    <collision name="spherical_wrist_1_link_capsule_cap_a">
      <origin xyz="0.0 -0.005 -0.038" rpy="0 0 0"/>
      <geometry><sphere radius="0.053"/></geometry>
    </collision>
    <collision name="spherical_wrist_1_link_capsule_cap_b">
      <origin xyz="0.0 -0.026 -0.107" rpy="0 0 0"/>
      <geometry><sphere radius="0.053"/></geometry>
    </collision>
  </link>
  <joint name="joint_5" type="continuous">
    <parent link="forearm_link"/>
    <child link="spherical_wrist_1_link"/>
    <origin xyz="0.0 -0.20843 -0.006375" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="9" velocity="1.2218"/>
    <dynamics damping="0.1" friction="0.0"/>
    <bayeskino:acceleration value="25.0"/>
  </joint>
  <link name="spherical_wrist_2_link">
    <inertial>
      <origin xyz="1e-06 -0.045483 -0.00965" rpy="0 0 0"/>
      <mass value="0.6781"/>
      <inertia ixx="0.001641" iyy="0.00041" izz="0.001641" ixy="0" ixz="0" iyz="-0.000278"/>
    </inertial>
    <collision name="spherical_wrist_2_link_capsule">
      <origin xyz="0.0 -0.0525 -0.0115" rpy="1.237212005295 -0.0 0.0"/>
      <geometry><cylinder radius="0.045" length="0.106892469"/></geometry>
    </collision>
    <collision name="spherical_wrist_2_link_capsule_cap_a">
      <origin xyz="0.0 -0.002 -0.029" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
    <collision name="spherical_wrist_2_link_capsule_cap_b">
      <origin xyz="0.0 -0.103 0.006" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
  </link>
  <joint name="joint_6" type="revolute">
    <parent link="spherical_wrist_1_link"/>
    <child link="spherical_wrist_2_link"/>
    <origin xyz="0.0 0.00017505 -0.10593" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.09" upper="2.09" effort="9" velocity="1.2218"/>
    <dynamics damping="0.1" friction="0.0"/>
    <bayeskino:acceleration value="25.0"/>
  </joint>
  <link name="bracelet_link">
    <inertial>
      <origin xyz="-9.3e-05 0.000132 -0.022905" rpy="0 0 0"/>
      <mass value="0.364"/>
      <inertia ixx="0.000214" iyy="0.000223" izz="0.00024" ixy="0" ixz="1e-06" iyz="-2e-06"/>
    </inertial>
    <collision name="bracelet_link_capsule">
      <origin xyz="0.0 0.0 -0.0385" rpy="3.14159265359 -0.0 0.0"/>
      <geometry><cylinder radius="0.039" length="0.033"/></geometry>
    </collision>
    <collision name="bracelet_link_capsule_cap_a">
      <origin xyz="0.0 0.0 -0.022" rpy="0 0 0"/>
      <geometry><sphere radius="0.039"/></geometry>
    </collision>
    <collision name="bracelet_link_capsule_cap_b">
      <origin xyz="0.0 0.0 -0.055" rpy="0 0 0"/>
      <geometry><sphere radius="0.039"/></geometry>
    </collision>
  </link>
  <joint name="joint_7" type="continuous">
    <parent link="spherical_wrist_2_link"/>
    <child link="bracelet_link"/>
    <origin xyz="0.0 -0.10593 -0.00017505" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="9" velocity="1.2218"/>
    <dynamics damping="0.1" friction="0.0"/>
    <bayeskino:acceleration value="25.0"/>
  </joint>
  <link name="end_effector_link">
    <collision name="end_effector_link_capsule">
      <origin xyz="0.0 0.0 0.0815" rpy="0.0 -0.0 0.0"/>
      <geometry><cylinder radius="0.076" length="0.033"/></geometry>
    </collision>
    <collision name="end_effector_link_capsule_cap_a">
      <origin xyz="0.0 0.0 0.065" rpy="0 0 0"/>
      <geometry><sphere radius="0.076"/></geometry>
    </collision>
    <collision name="end_effector_link_capsule_cap_b">
      <origin xyz="0.0 0.0 0.098" rpy="0 0 0"/>
      <geometry><sphere radius="0.076"/></geometry>
    </collision>
  </link>
  <joint name="end_effector" type="fixed">
    <parent link="bracelet_link"/>
    <child link="end_effector_link"/>
    <origin xyz="0 0 -0.061525" rpy="3.141592653589793 0 0"/>
  </joint>
  <link name="tool_frame"/>
  <joint name="tool_frame_joint" type="fixed">
    <parent link="end_effector_link"/>
    <child link="tool_frame"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
  </joint>
</robot>
