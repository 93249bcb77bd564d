<?xml version="1.0"?>
<!--
  UR5 for spinetwin, written from the UR5's published Denavit-Hartenberg parameters
  (d1 0.089159, a2 -0.425, a3 -0.39225, d4 0.10915, d5 0.09465, d6 0.0823 m;
  alpha pi/2, 0, 0, pi/2, -pi/2, 0), link masses (3.7, 8.393, 2.33, 1.219, 1.219,
  0.1879 kg) and centres of mass from the manufacturer's dynamics table, joint limits
  (+/- 2 pi, elbow +/- pi; 180 deg/s).
  Each joint sits at the previous DH frame with its axis along z; the fixed DH part
  Tz(d) Tx(a) Rx(alpha) is the next joint's origin, so link_i's frame is DH frame i-1
  turned by theta_i. Inertias are approximated as solid cylinders; shapes are simple
  cylinders and boxes.
  Tool: Robotiq FT300 (75 mm diameter, 37.5 mm), a probe holder and a linear probe,
  1 kg in all; the TCP (probe face centre) is 0.315 m along the flange z axis. The
  `tcp` link is an empty frame: loaders that drop empty links lose it, so spinetwin
  applies the TCP offset itself.
-->
<robot name="ur5_ultrasound">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.00443" ixy="0" ixz="0" iyy="0.00443" iyz="0" izz="0.0072"/>
    </inertial>
    <visual><origin xyz="0 0 0.03"/><geometry><cylinder radius="0.075" length="0.06"/></geometry></visual>
    <collision><origin xyz="0 0 0.03"/><geometry><cylinder radius="0.075" length="0.06"/></geometry></collision>
  </link>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="150" velocity="3.141593"/>
  </joint>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 -0.00193 0.06355" rpy="0 0 0"/>
      <mass value="3.7"/>
      <inertia ixx="0.0103" ixy="0" ixz="0" iyy="0.0103" iyz="0" izz="0.00666"/>
    </inertial>
    <visual><origin xyz="0 0 0.06"/><geometry><cylinder radius="0.06" length="0.15"/></geometry></visual>
    <collision><origin xyz="0 0 0.06"/><geometry><cylinder radius="0.06" length="0.15"/></geometry></collision>
  </link>

  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.089159" rpy="1.570796 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="150" velocity="3.141593"/>
  </joint>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.2125 0 0.11336" rpy="0 0 0"/>
      <mass value="8.393"/>
      <inertia ixx="0.0151" ixy="0" ixz="0" iyy="0.134" iyz="0" izz="0.134"/>
    </inertial>
    <visual><origin xyz="-0.2125 0 0.13585" rpy="0 1.570796 0"/><geometry><cylinder radius="0.06" length="0.425"/></geometry></visual>
    <collision><origin xyz="-0.2125 0 0.13585" rpy="0 1.570796 0"/><geometry><cylinder radius="0.06" length="0.425"/></geometry></collision>
  </link>

  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141593" upper="3.141593" effort="150" velocity="3.141593"/>
  </joint>
  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.24225 0 0.0265" rpy="0 0 0"/>
      <mass value="2.33"/>
      <inertia ixx="0.00291" ixy="0" ixz="0" iyy="0.0313" iyz="0" izz="0.0313"/>
    </inertial>
    <visual><origin xyz="-0.196125 0 0.0165" rpy="0 1.570796 0"/><geometry><cylinder radius="0.05" length="0.39225"/></geometry></visual>
    <collision><origin xyz="-0.196125 0 0.0165" rpy="0 1.570796 0"/><geometry><cylinder radius="0.05" length="0.39225"/></geometry></collision>
  </link>

  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.39225 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="28" velocity="3.141593"/>
  </joint>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 -0.01634 0.10735" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.00208" ixy="0" ixz="0" iyy="0.00208" iyz="0" izz="0.00123"/>
    </inertial>
    <visual><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></visual>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></collision>
  </link>

  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.10915" rpy="1.570796 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="28" velocity="3.141593"/>
  </joint>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0.01634 0.09285" rpy="0 0 0"/>
      <mass value="1.219"/>
      <inertia ixx="0.00208" ixy="0" ixz="0" iyy="0.00208" iyz="0" izz="0.00123"/>
    </inertial>
    <visual><origin xyz="0 0 0.09"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></visual>
    <collision><origin xyz="0 0 0.09"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></collision>
  </link>

  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="-1.570796 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="28" velocity="3.141593"/>
  </joint>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0 0.08114" rpy="0 0 0"/>
      <mass value="0.1879"/>
      <inertia ixx="0.0000893" ixy="0" ixz="0" iyy="0.0000893" iyz="0" izz="0.00015"/>
    </inertial>
    <visual><origin xyz="0 0 0.07"/><geometry><cylinder radius="0.04" length="0.03"/></geometry></visual>
    <collision><origin xyz="0 0 0.07"/><geometry><cylinder radius="0.04" length="0.03"/></geometry></collision>
  </link>

  <!-- The flange (DH frame 6) carries the tool: FT300, holder, probe. -->
  <joint name="tool_mount" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="probe_tool"/>
    <origin xyz="0 0 0.0823" rpy="0 0 0"/>
  </joint>
  <link name="probe_tool">
    <inertial>
      <origin xyz="0 0 0.13" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0062" ixy="0" ixz="0" iyy="0.0060" iyz="0" izz="0.0011"/>
    </inertial>
    <visual><origin xyz="0 0 0.01875"/><geometry><cylinder radius="0.0375" length="0.0375"/></geometry></visual>
    <visual><origin xyz="0 0 0.12"/><geometry><box size="0.05 0.04 0.165"/></geometry></visual>
    <visual><origin xyz="0 0 0.27"/><geometry><box size="0.085 0.02 0.09"/></geometry></visual>
    <collision><origin xyz="0 0 0.16"/><geometry><box size="0.085 0.04 0.31"/></geometry></collision>
  </link>

  <joint name="tcp_joint" type="fixed">
    <parent link="probe_tool"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.315" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>
</robot>
