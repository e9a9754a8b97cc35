<?xml version="1.0"?>
<!-- ABB IRB 6640-185/2.80, a spot welding robot (185 kg payload, 2.8 m reach), with a
     servo spot welding gun on its flange. Kinematics (joint offsets, axis directions,
     limits, speeds) from ABB's published product specification, in the ROS-Industrial
     frame conventions (base_link at the floor, tool0 with z out of the flange).
     Collision geometry: primitive shapes drawn around each link, written for cellc, and
     an STL mesh of the gun. See README.md. -->
<robot name="abb_irb6640_185_280">
  <link name="base_link">
    <collision>
      <origin xyz="0 0 0.28" rpy="0 0 0"/>
      <geometry><cylinder radius="0.42" length="0.56"/></geometry>
    </collision>
  </link>
  <link name="link_1">
    <collision>
      <origin xyz="0.05 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.84 0.70 0.44"/></geometry>
    </collision>
  </link>
  <link name="link_2">
    <collision>
      <origin xyz="0 0 0.54" rpy="0 0 0"/>
      <geometry><box size="0.30 0.36 1.32"/></geometry>
    </collision>
  </link>
  <link name="link_3">
    <collision>
      <origin xyz="0.05 0 0.18" rpy="0 0 0"/>
      <geometry><box size="0.66 0.42 0.46"/></geometry>
    </collision>
  </link>
  <link name="link_4">
    <collision>
      <origin xyz="0.66 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.15" length="1.18"/></geometry>
    </collision>
  </link>
  <link name="link_5">
    <collision>
      <origin xyz="0.04 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.17"/></geometry>
    </collision>
  </link>
  <link name="link_6">
    <collision>
      <origin xyz="0.03 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.10" length="0.06"/></geometry>
    </collision>
  </link>
  <link name="tool0"/>
  <link name="gun">
    <collision>
      <geometry><mesh filename="spot_gun.stl"/></geometry>
    </collision>
  </link>
  <link name="link_cylinder">
    <collision>
      <origin xyz="0 0 0.32" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.64"/></geometry>
    </collision>
  </link>
  <joint name="joint_1" type="revolute">
    <origin xyz="0 0 0.780" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="link_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="2.967" effort="0" velocity="1.745"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <origin xyz="0.320 0 0" rpy="0 0 0"/>
    <parent link="link_1"/>
    <child link="link_2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.134" upper="1.4835" effort="0" velocity="1.571"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <origin xyz="0 0 1.075" rpy="0 0 0"/>
    <parent link="link_2"/>
    <child link="link_3"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.142" upper="1.222" effort="0" velocity="1.571"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <origin xyz="0 0 0.200" rpy="0 0 0"/>
    <parent link="link_3"/>
    <child link="link_4"/>
    <axis xyz="1 0 0"/>
    <limit lower="-5.236" upper="5.236" effort="0" velocity="2.967"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <origin xyz="1.392 0 0" rpy="0 0 0"/>
    <parent link="link_4"/>
    <child link="link_5"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094" upper="2.094" effort="0" velocity="2.094"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <origin xyz="0.200 0 0" rpy="0 0 0"/>
    <parent link="link_5"/>
    <child link="link_6"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.283" upper="6.283" effort="0" velocity="3.316"/>
  </joint>
  <joint name="joint_6-tool0" type="fixed">
    <origin xyz="0 0 0" rpy="0 1.5707963268 0"/>
    <parent link="link_6"/>
    <child link="tool0"/>
  </joint>
  <joint name="tool0-gun" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="tool0"/>
    <child link="gun"/>
  </joint>
  <!-- the balancing cylinder behind axis 2 turns with a quarter of axis 2 -->
  <joint name="joint_cylinder" type="continuous">
    <origin xyz="-0.3647 0 -0.1455" rpy="0 0 0"/>
    <parent link="link_1"/>
    <child link="link_cylinder"/>
    <axis xyz="0 1 0"/>
    <mimic joint="joint_2" multiplier="-0.25"/>
  </joint>
</robot>
