<?xml version="1.0"?>
<!-- ABB IRB 4600-60/2.05 (60 kg payload, 2.05 m reach). Kinematics (joint offsets,
     axis directions, limits, speeds) from ABB's published product specification, in
     the ROS-Industrial frame conventions. Collision geometry: primitive shapes drawn
     around each link, written for cellc. See README.md. -->
<robot name="abb_irb4600_60_205">
  <link name="base_link">
    <collision>
      <origin xyz="0 0 0.17" rpy="0 0 0"/>
      <geometry><box size="0.68 0.52 0.34"/></geometry>
    </collision>
  </link>
  <link name="link_1">
    <collision>
      <origin xyz="0.08 0 0.38" rpy="0 0 0"/>
      <geometry><cylinder radius="0.28" length="0.40"/></geometry>
    </collision>
  </link>
  <link name="link_2">
    <collision>
      <origin xyz="0 0 0.45" rpy="0 0 0"/>
      <geometry><box size="0.24 0.30 1.10"/></geometry>
    </collision>
  </link>
  <link name="link_3">
    <collision>
      <origin xyz="0.02 0 0.12" rpy="0 0 0"/>
      <geometry><box size="0.46 0.32 0.36"/></geometry>
    </collision>
  </link>
  <link name="link_4">
    <collision>
      <origin xyz="0.46 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.11" length="0.82"/></geometry>
    </collision>
  </link>
  <link name="link_5">
    <collision>
      <geometry><sphere radius="0.12"/></geometry>
    </collision>
  </link>
  <link name="link_6">
    <collision>
      <origin xyz="0.01 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.07" length="0.03"/></geometry>
    </collision>
  </link>
  <link name="tool0"/>
  <joint name="joint_1" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="link_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="0" velocity="3.054"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <origin xyz="0.175 0 0.495" rpy="0 0 0"/>
    <parent link="link_1"/>
    <child link="link_2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5708" upper="2.618" effort="0" velocity="3.054"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <origin xyz="0 0 0.900" rpy="0 0 0"/>
    <parent link="link_2"/>
    <child link="link_3"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="1.309" effort="0" velocity="3.054"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <origin xyz="0 0 0.175" rpy="0 0 0"/>
    <parent link="link_3"/>
    <child link="link_4"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.9813" upper="6.9813" effort="0" velocity="4.363"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <origin xyz="0.960 0 0" rpy="0 0 0"/>
    <parent link="link_4"/>
    <child link="link_5"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.1817" upper="2.1817" effort="0" velocity="4.363"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <origin xyz="0.135 0 0" rpy="0 0 0"/>
    <parent link="link_5"/>
    <child link="link_6"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.9813" upper="6.9813" effort="0" velocity="6.283"/>
  </joint>
  <joint name="joint_6-tool0" type="fixed">
    <origin xyz="0 0 0" rpy="0 1.5707963268 0"/>
    <parent link="link_6"/>
    <child link="tool0"/>
  </joint>
</robot>
