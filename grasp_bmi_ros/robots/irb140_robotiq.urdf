<?xml version="1.0"?>
<!--
  ABB IRB140 arm with a Robotiq 3-finger hand: the "simple" model of Dai, Majumdar and
  Tedrake (2015), 15 revolute joints. Joint origins, axes and limits, the palm box and the
  finger link boxes are copied verbatim from the kinematics reference tables. No meshes
  exist for this model, so the arm links are boxes and cylinders of roughly the real
  size; they are for display and coarse collision only, the grasp code never uses them.
-->
<robot name="irb140_robotiq">
  <material name="abb_orange">
    <color rgba="0.95 0.45 0.1 1"/>
  </material>
  <material name="robotiq_grey">
    <color rgba="0.3 0.3 0.3 1"/>
  </material>

  <!-- ================= Arm ================= -->
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.05475" rpy="0 0 0"/>
      <geometry><cylinder radius="0.13" length="0.1095"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05475" rpy="0 0 0"/>
      <geometry><cylinder radius="0.13" length="0.1095"/></geometry>
    </collision>
  </link>

  <!-- link_1 frame: -y points up the column, the shoulder sits 0.2425 above it -->
  <link name="link_1">
    <visual>
      <origin xyz="0.035 -0.12125 0" rpy="0 0 0"/>
      <geometry><box size="0.24 0.2425 0.2"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="0.035 -0.12125 0" rpy="0 0 0"/>
      <geometry><box size="0.24 0.2425 0.2"/></geometry>
    </collision>
  </link>

  <!-- upper arm: 0.360 between shoulder and elbow along -y -->
  <link name="link_2">
    <visual>
      <origin xyz="0 -0.18 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.46 0.1"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="0 -0.18 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.46 0.1"/></geometry>
    </collision>
  </link>

  <!-- elbow housing and forearm root, reaching back past the elbow axis -->
  <link name="link_3">
    <visual>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <geometry><box size="0.28 0.12 0.12"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <geometry><box size="0.28 0.12 0.12"/></geometry>
    </collision>
  </link>

  <!-- forearm tube along x up to the wrist centre (URDF cylinders lie along z) -->
  <link name="link_4">
    <visual>
      <origin xyz="0.08075 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.1615"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="0.08075 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.1615"/></geometry>
    </collision>
  </link>

  <!-- wrist housing centred on the joint5 axis -->
  <link name="link_5">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.09"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.09"/></geometry>
    </collision>
  </link>

  <!-- tool flange and hand coupling along x towards the palm -->
  <link name="link_6">
    <visual>
      <origin xyz="0.035 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.07"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0.035 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.07"/></geometry>
    </collision>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.1095" rpy="-1.57079 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265359" upper="3.14159265359" effort="100" velocity="3.49"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.07 -0.2425 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.57079633" upper="1.91986218" effort="100" velocity="3.49"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 -0.360 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.01425728" upper="0.87266463" effort="100" velocity="4.54"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0.2185 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.49065850" upper="3.49065850" effort="50" velocity="6.28"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.1615 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-2.09439510" upper="2.09439510" effort="50" velocity="6.28"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.065 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.98131701" upper="6.98131701" effort="50" velocity="7.85"/>
  </joint>

  <!-- ================= Hand ================= -->
  <!-- the palm carries only the reference palm plate (its centre is the IK point) -->
  <link name="palm">
    <visual>
      <origin xyz="0 0.046 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.01 0.1"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0.046 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.01 0.1"/></geometry>
    </collision>
  </link>

  <joint name="robotiq_hand_joint" type="fixed">
    <parent link="link_6"/>
    <child link="palm"/>
    <origin xyz="0.11904 0 0" rpy="0 0 -1.57079"/>
  </joint>
  <joint name="palm_finger_1_joint" type="fixed">
    <parent link="palm"/>
    <child link="finger_1_link_0"/>
    <origin xyz="-0.0455 0.0214 0.036" rpy="0 3.1416 -1.57"/>
  </joint>
  <joint name="palm_finger_2_joint" type="fixed">
    <parent link="palm"/>
    <child link="finger_2_link_0"/>
    <origin xyz="-0.0455 0.0214 -0.036" rpy="0 3.1416 -1.57"/>
  </joint>
  <joint name="palm_finger_middle_joint" type="fixed">
    <parent link="palm"/>
    <child link="finger_middle_link_0"/>
    <origin xyz="0.0455 0.0214 0" rpy="0 0 1.57"/>
  </joint>

  <!--
    The three fingers share one chain. The reference gives no link_0 geometry, so the
    knuckle gets a small box spanning its 0.020 offset.
  -->

  <!-- finger_1 -->
  <link name="finger_1_link_0">
    <visual>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.02 0.03"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.02 0.03"/></geometry>
    </collision>
  </link>
  <link name="finger_1_link_1">
    <visual>
      <origin xyz="0.03 -0.0145 0" rpy="0 0 -0.52"/>
      <geometry><box size="0.028 0.01 0.03"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0.03 -0.0145 0" rpy="0 0 -0.52"/>
      <geometry><box size="0.028 0.01 0.03"/></geometry>
    </collision>
  </link>
  <link name="finger_1_link_2">
    <visual>
      <origin xyz="0.02 0.0025 -0.0005" rpy="0 0 0"/>
      <geometry><box size="0.018 0.01 0.03"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0.02 0.0025 -0.0005" rpy="0 0 0"/>
      <geometry><box size="0.018 0.01 0.03"/></geometry>
    </collision>
  </link>
  <link name="finger_1_link_3">
    <visual>
      <origin xyz="0.02 0.015 0" rpy="0 0 0.52"/>
      <geometry><box size="0.025 0.01 0.03"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0.02 0.015 0" rpy="0 0 0.52"/>
      <geometry><box size="0.025 0.01 0.03"/></geometry>
    </collision>
  </link>
  <joint name="finger_1_joint_0" type="revolute">
    <parent link="finger_1_link_0"/>
    <child link="finger_1_link_1"/>
    <origin xyz="0.020 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.055" effort="60" velocity="1.0"/>
  </joint>
  <joint name="finger_1_joint_1" type="revolute">
    <parent link="finger_1_link_1"/>
    <child link="finger_1_link_2"/>
    <origin xyz="0.050 -0.028 0" rpy="0 0 -0.52"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.5708" effort="60" velocity="1.0"/>
  </joint>
  <joint name="finger_1_joint_2" type="revolute">
    <parent link="finger_1_link_2"/>
    <child link="finger_1_link_3"/>
    <origin xyz="0.039 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7854" upper="3.1416" effort="60" velocity="1.0"/>
  </joint>

  <!-- finger_2 -->
  <link name="finger_2_link_0">
    <visual>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.02 0.03"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.02 0.03"/></geometry>
    </collision>
  </link>
  <link name="finger_2_link_1">
    <visual>
      <origin xyz="0.03 -0.0145 0" rpy="0 0 -0.52"/>
      <geometry><box size="0.028 0.01 0.03"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0.03 -0.0145 0" rpy="0 0 -0.52"/>
      <geometry><box size="0.028 0.01 0.03"/></geometry>
    </collision>
  </link>
  <link name="finger_2_link_2">
    <visual>
      <origin xyz="0.02 0.0025 -0.0005" rpy="0 0 0"/>
      <geometry><box size="0.018 0.01 0.03"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0.02 0.0025 -0.0005" rpy="0 0 0"/>
      <geometry><box size="0.018 0.01 0.03"/></geometry>
    </collision>
  </link>
  <link name="finger_2_link_3">
    <visual>
      <origin xyz="0.02 0.015 0" rpy="0 0 0.52"/>
      <geometry><box size="0.025 0.01 0.03"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0.02 0.015 0" rpy="0 0 0.52"/>
      <geometry><box size="0.025 0.01 0.03"/></geometry>
    </collision>
  </link>
  <joint name="finger_2_joint_0" type="revolute">
    <parent link="finger_2_link_0"/>
    <child link="finger_2_link_1"/>
    <origin xyz="0.020 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.055" effort="60" velocity="1.0"/>
  </joint>
  <joint name="finger_2_joint_1" type="revolute">
    <parent link="finger_2_link_1"/>
    <child link="finger_2_link_2"/>
    <origin xyz="0.050 -0.028 0" rpy="0 0 -0.52"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.5708" effort="60" velocity="1.0"/>
  </joint>
  <joint name="finger_2_joint_2" type="revolute">
    <parent link="finger_2_link_2"/>
    <child link="finger_2_link_3"/>
    <origin xyz="0.039 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7854" upper="3.1416" effort="60" velocity="1.0"/>
  </joint>

  <!-- finger_middle -->
  <link name="finger_middle_link_0">
    <visual>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.02 0.03"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.02 0.03"/></geometry>
    </collision>
  </link>
  <link name="finger_middle_link_1">
    <visual>
      <origin xyz="0.03 -0.0145 0" rpy="0 0 -0.52"/>
      <geometry><box size="0.028 0.01 0.03"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0.03 -0.0145 0" rpy="0 0 -0.52"/>
      <geometry><box size="0.028 0.01 0.03"/></geometry>
    </collision>
  </link>
  <link name="finger_middle_link_2">
    <visual>
      <origin xyz="0.02 0.0025 -0.0005" rpy="0 0 0"/>
      <geometry><box size="0.018 0.01 0.03"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0.02 0.0025 -0.0005" rpy="0 0 0"/>
      <geometry><box size="0.018 0.01 0.03"/></geometry>
    </collision>
  </link>
  <link name="finger_middle_link_3">
    <visual>
      <origin xyz="0.02 0.015 0" rpy="0 0 0.52"/>
      <geometry><box size="0.025 0.01 0.03"/></geometry>
      <material name="robotiq_grey"/>
    </visual>
    <collision>
      <origin xyz="0.02 0.015 0" rpy="0 0 0.52"/>
      <geometry><box size="0.025 0.01 0.03"/></geometry>
    </collision>
  </link>
  <joint name="finger_middle_joint_0" type="revolute">
    <parent link="finger_middle_link_0"/>
    <child link="finger_middle_link_1"/>
    <origin xyz="0.020 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.055" effort="60" velocity="1.0"/>
  </joint>
  <joint name="finger_middle_joint_1" type="revolute">
    <parent link="finger_middle_link_1"/>
    <child link="finger_middle_link_2"/>
    <origin xyz="0.050 -0.028 0" rpy="0 0 -0.52"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.5708" effort="60" velocity="1.0"/>
  </joint>
  <joint name="finger_middle_joint_2" type="revolute">
    <parent link="finger_middle_link_2"/>
    <child link="finger_middle_link_3"/>
    <origin xyz="0.039 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7854" upper="3.1416" effort="60" velocity="1.0"/>
  </joint>
</robot>
