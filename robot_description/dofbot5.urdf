<?xml version="1.0"?>
<!-- The paper's 5-axis arm, equation (1): base 74 mm, shoulder 29 mm, links 82.85 mm, tool 71.5 mm.
     All frames keep the base orientation at zero. tool0 is the tool point of equation (1).
     Units are metres and radians, as URDF requires. -->
<robot name="dofbot5">
  <material name="yellow"><color rgba="0.95 0.75 0.1 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.17 1"/></material>
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.037" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.074"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.037" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.074"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.003" rpy="0 0 0"/>
      <geometry><box size="0.11 0.09 0.006"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.003" rpy="0 0 0"/>
      <geometry><box size="0.11 0.09 0.006"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <link name="link1">
    <visual>
      <origin xyz="0 0 0.006" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.012"/></geometry>
      <material name="yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.006" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.012"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.0145" rpy="0 0 0"/>
      <geometry><box size="0.03 0.05 0.029"/></geometry>
      <material name="yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0145" rpy="0 0 0"/>
      <geometry><box size="0.03 0.05 0.029"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <link name="link2">
    <visual>
      <origin xyz="0 0 0.04143" rpy="0 0 0"/>
      <geometry><box size="0.022 0.04 0.0829"/></geometry>
      <material name="yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04143" rpy="0 0 0"/>
      <geometry><box size="0.022 0.04 0.0829"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.012" length="0.046"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.012" length="0.046"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <link name="link3">
    <visual>
      <origin xyz="0 0 0.04143" rpy="0 0 0"/>
      <geometry><box size="0.02 0.036 0.0829"/></geometry>
      <material name="yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04143" rpy="0 0 0"/>
      <geometry><box size="0.02 0.036 0.0829"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.011" length="0.042"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.011" length="0.042"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.07"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <link name="link4">
    <visual>
      <origin xyz="0.019 0 0" rpy="0 0 0"/>
      <geometry><box size="0.038 0.032 0.022"/></geometry>
      <material name="yellow"/>
    </visual>
    <collision>
      <origin xyz="0.019 0 0" rpy="0 0 0"/>
      <geometry><box size="0.038 0.032 0.022"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.01" length="0.038"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.01" length="0.038"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <link name="link5">
    <visual>
      <origin xyz="-0.027 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.012" length="0.012"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="-0.027 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.012" length="0.012"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.018 0 0" rpy="0 0 0"/>
      <geometry><box size="0.012 0.05 0.024"/></geometry>
      <material name="yellow"/>
    </visual>
    <collision>
      <origin xyz="-0.018 0 0" rpy="0 0 0"/>
      <geometry><box size="0.012 0.05 0.024"/></geometry>
    </collision>
    <inertial>
      <origin xyz="-0.02 0 0" rpy="0 0 0"/>
      <mass value="0.04"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <link name="finger_left">
    <visual>
      <origin xyz="-0.015 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.006 0.016"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="-0.015 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.006 0.016"/></geometry>
    </collision>
    <inertial>
      <origin xyz="-0.015 0 0" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <link name="finger_right">
    <visual>
      <origin xyz="-0.015 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.006 0.016"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="-0.015 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.006 0.016"/></geometry>
    </collision>
    <inertial>
      <origin xyz="-0.015 0 0" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <link name="tool0"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.074" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="1.5" velocity="3.141592653589793"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.029" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="1.5" velocity="3.141592653589793"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.08285" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="1.5" velocity="3.141592653589793"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.08285" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="0.0" effort="1.5" velocity="3.141592653589793"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.0715 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.5707963267948966" upper="3.141592653589793" effort="1.5" velocity="3.141592653589793"/>
  </joint>
  <joint name="finger_left_joint" type="fixed">
    <parent link="link5"/>
    <child link="finger_left"/>
    <origin xyz="0 0.016 0" rpy="0 0 0"/>
  </joint>
  <joint name="finger_right_joint" type="fixed">
    <parent link="link5"/>
    <child link="finger_right"/>
    <origin xyz="0 -0.016 0" rpy="0 0 0"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link5"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
