<?xml version="1.0"?>
<!--
  Franka Emika Panda 7-DoF with the Franka Hand, written for bayeskino from Franka's published
  kinematic parameters (FCI documentation, "Robot and interface specifications": the
  modified Denavit-Hartenberg table, Craig's convention T = Rx(alpha) Tx(a) Rz(theta) Tz(d)):

    joint    a (m)    d (m)   alpha (rad)
    1        0        0.333    0
    2        0        0       -pi/2
    3        0        0.316    pi/2
    4        0.0825   0        pi/2
    5       -0.0825   0.384   -pi/2
    6        0        0        pi/2
    7        0.088    0        pi/2
    flange   0        0.107    0

  Each row is a URDF joint origin xyz = (a, -sin(alpha) d, cos(alpha) d), rpy = (alpha, 0, 0),
  axis z (Rx(alpha) Tz(d) = Trans(Rx(alpha) (0, 0, d)) Rx(alpha)), with exact pi/2. The hand
  sits on the flange turned -pi/4 about z, its tool centre point (panda_hand_tcp, the
  end effector) 0.1034 m along its z (Franka Hand documentation). Limits from Franka's
  "Limits for Panda" table: positions, velocities 2.175 / 2.61 rad/s, torques 87 / 12 N m, and
  the acceleration limits 15 / 7.5 / 10 / 12.5 / 15 / 20 / 20 rad/s^2 (read by bayeskino
  from the bayeskino:acceleration elements; URDF has no field for them).
  No meshes and no inertials (the kinematics, the planner and the collision checks need
  neither; bayeskino's MuJoCo playback of this arm is not supported). Every link carries one
  collision capsule, written as a cylinder plus two end spheres named <link>_capsule /
  <link>_capsule_cap_a / <link>_capsule_cap_b, sized by bayeskino to cover the arm's housings
  (a choice, not a Franka model): link0 the base column, link1-link7 the housings and tubes,
  panda_hand the hand body (0.23 m across), panda_hand_tcp the open fingers.
-->
<robot name="franka_panda" xmlns:bayeskino="https://bayeskino.invalid/urdf">

  <link name="panda_link0">
    <collision name="panda_link0_capsule">
      <origin xyz="-0.015 0 0.095" rpy="0 0.321750554397 0"/>
      <geometry><cylinder radius="0.085" length="0.094868330"/></geometry>
    </collision>
    <collision name="panda_link0_capsule_cap_a">
      <origin xyz="-0.03 0 0.05" rpy="0 0 0"/>
      <geometry><sphere radius="0.085"/></geometry>
    </collision>
    <collision name="panda_link0_capsule_cap_b">
      <origin xyz="0 0 0.14" rpy="0 0 0"/>
      <geometry><sphere radius="0.085"/></geometry>
    </collision>
  </link>
  <link name="panda_link1">
    <collision name="panda_link1_capsule">
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.160000000"/></geometry>
    </collision>
    <collision name="panda_link1_capsule_cap_a">
      <origin xyz="0 0 -0.18" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision name="panda_link1_capsule_cap_b">
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
    <bayeskino:acceleration value="15.0"/>
  </joint>
  <link name="panda_link2">
    <collision name="panda_link2_capsule">
      <origin xyz="0 -0.095 0" rpy="1.570796326795 0 0"/>
      <geometry><cylinder radius="0.07" length="0.190000000"/></geometry>
    </collision>
    <collision name="panda_link2_capsule_cap_a">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision name="panda_link2_capsule_cap_b">
      <origin xyz="0 -0.19 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/>
    <bayeskino:acceleration value="7.5"/>
  </joint>
  <link name="panda_link3">
    <collision name="panda_link3_capsule">
      <origin xyz="0.04125 0 -0.065" rpy="0 0.565483888155 0"/>
      <geometry><cylinder radius="0.065" length="0.153968341"/></geometry>
    </collision>
    <collision name="panda_link3_capsule_cap_a">
      <origin xyz="0 0 -0.13" rpy="0 0 0"/>
      <geometry><sphere radius="0.065"/></geometry>
    </collision>
    <collision name="panda_link3_capsule_cap_b">
      <origin xyz="0.0825 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.065"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
    <bayeskino:acceleration value="10.0"/>
  </joint>
  <link name="panda_link4">
    <collision name="panda_link4_capsule">
      <origin xyz="-0.04 0.05 0" rpy="-0.896055384571 -1.570796326795 0"/>
      <geometry><cylinder radius="0.065" length="0.128062485"/></geometry>
    </collision>
    <collision name="panda_link4_capsule_cap_a">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.065"/></geometry>
    </collision>
    <collision name="panda_link4_capsule_cap_b">
      <origin xyz="-0.08 0.1 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.065"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/>
    <bayeskino:acceleration value="12.5"/>
  </joint>
  <link name="panda_link5">
    <collision name="panda_link5_capsule">
      <origin xyz="0 0.05 -0.13" rpy="-0.321750554397 0 0"/>
      <geometry><cylinder radius="0.06" length="0.189736660"/></geometry>
    </collision>
    <collision name="panda_link5_capsule_cap_a">
      <origin xyz="0 0.02 -0.22" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link5_capsule_cap_b">
      <origin xyz="0 0.08 -0.04" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
    <bayeskino:acceleration value="15.0"/>
  </joint>
  <link name="panda_link6">
    <collision name="panda_link6_capsule">
      <origin xyz="0.044 0 0" rpy="0 1.570796326795 0"/>
      <geometry><cylinder radius="0.06" length="0.088000000"/></geometry>
    </collision>
    <collision name="panda_link6_capsule_cap_a">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
    <collision name="panda_link6_capsule_cap_b">
      <origin xyz="0.088 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/>
    <bayeskino:acceleration value="20.0"/>
  </joint>
  <link name="panda_link7">
    <collision name="panda_link7_capsule">
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.070000000"/></geometry>
    </collision>
    <collision name="panda_link7_capsule_cap_a">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
    </collision>
    <collision name="panda_link7_capsule_cap_b">
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
    <bayeskino:acceleration value="20.0"/>
  </joint>
  <link name="panda_link8"/>
  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <link name="panda_hand">
    <collision name="panda_hand_capsule">
      <origin xyz="0 0 0.04" rpy="-1.570796326795 0 0"/>
      <geometry><cylinder radius="0.04" length="0.150000000"/></geometry>
    </collision>
    <collision name="panda_hand_capsule_cap_a">
      <origin xyz="0 -0.075 0.04" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
    <collision name="panda_hand_capsule_cap_b">
      <origin xyz="0 0.075 0.04" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
  </link>
  <joint name="panda_hand_joint" type="fixed">
    <parent link="panda_link8"/>
    <child link="panda_hand"/>
    <origin xyz="0 0 0" rpy="0 0 -0.7853981633974483"/>
  </joint>
  <link name="panda_hand_tcp">
    <collision name="panda_hand_tcp_capsule">
      <origin xyz="0 0 -0.02" rpy="-1.570796326795 0 0"/>
      <geometry><cylinder radius="0.025" length="0.080000000"/></geometry>
    </collision>
    <collision name="panda_hand_tcp_capsule_cap_a">
      <origin xyz="0 -0.04 -0.02" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
    </collision>
    <collision name="panda_hand_tcp_capsule_cap_b">
      <origin xyz="0 0.04 -0.02" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
    </collision>
  </link>
  <joint name="panda_hand_tcp_joint" type="fixed">
    <parent link="panda_hand"/>
    <child link="panda_hand_tcp"/>
    <origin xyz="0 0 0.1034" rpy="0 0 0"/>
  </joint>
</robot>
