<?xml version="1.0"?>
<!--
  Allegro Hand (Wonik Robotics), right, 16 DoF: the t2r-allegro plugin's model.

  Written for t2r-toolkit from the kinematic figures of the public Allegro Hand URDF
  (SimLab, BSD-2-Clause, as modified by the dex-urdf authors): joint origins, axes and
  limits, link masses and collision boxes. Inertias are those of solid boxes of the link
  mass (diagonal, about the box centre; base_link's three boxes share its mass by volume).

  Frames (base_link): +z along the straight fingers, +x out of the palm (positive flexion
  moves the fingers towards +x), +y towards the thumb. Fingers: index = joints 0-3,
  middle 4-7, ring 8-11, thumb 12-15; the fixed *_tip links are the fingertip frames.

  Collisions are primitives named {link}_{k} (k = index in the link's list). The original
  fingertip meshes are replaced by a 12 mm sphere, {tiplink}_pad, whose far pole is the tip
  frame. palm_pad_1..4 are 2.5 mm plates standing 2 mm proud of the palmar face (x = +0.0117)
  in quadrants split at the middle finger's line (y = 0) and the seam of the palm boxes
  (z = -0.0454): 1 finger/thumb side, 2 finger/little side, 3 wrist/thumb, 4 wrist/little.
  The thumb's base (link_12.0) swings in front of most of palm_pad_3 as the thumb opposes.
  No visuals.
-->
<robot name="allegro_right">
  <link name="base_link">
    <inertial>
      <origin xyz="-0.009034 -0.007688 -0.04264" rpy="0 0 0"/>
      <mass value="0.4154"/>
      <inertia ixx="6.884e-04" ixy="0" ixz="0" iyy="3.844e-04" iyz="0" izz="4.226e-04"/>
    </inertial>
    <collision name="base_link_0">
      <origin xyz="-0.009 0 -0.023" rpy="0 0 0"/>
      <geometry><box size="0.0414 0.112 0.0448"/></geometry>
    </collision>
    <collision name="base_link_1">
      <origin xyz="-0.009 -0.0253 -0.0667" rpy="0 0 0"/>
      <geometry><box size="0.0414 0.0538 0.0428"/></geometry>
    </collision>
    <collision name="base_link_2">
      <origin xyz="-0.0093 -0.00557 -0.08874" rpy="0 0 0"/>
      <geometry><box size="0.0414 0.072 0.013"/></geometry>
    </collision>
    <!-- tactile palm pads (quadrants of the palmar face; see the header) -->
    <collision name="palm_pad_1">
      <origin xyz="0.01245 0.028 -0.023" rpy="0 0 0"/>
      <geometry><box size="0.0025 0.055 0.0438"/></geometry>
    </collision>
    <collision name="palm_pad_2">
      <origin xyz="0.01245 -0.028 -0.023" rpy="0 0 0"/>
      <geometry><box size="0.0025 0.055 0.0438"/></geometry>
    </collision>
    <collision name="palm_pad_3">
      <origin xyz="0.01245 0.0152 -0.0703" rpy="0 0 0"/>
      <geometry><box size="0.0025 0.0294 0.0488"/></geometry>
    </collision>
    <collision name="palm_pad_4">
      <origin xyz="0.01245 -0.0261 -0.0703" rpy="0 0 0"/>
      <geometry><box size="0.0025 0.0512 0.0488"/></geometry>
    </collision>
  </link>
  <!-- fixed frames of the source URDF (no geometry) -->
  <link name="palm"/>
  <joint name="palm_joint" type="fixed">
    <parent link="base_link"/>
    <child link="palm"/>
    <origin xyz="0 0 -0.065" rpy="0 0 0"/>
  </joint>
  <link name="wrist"/>
  <joint name="wrist_joint" type="fixed">
    <parent link="palm"/>
    <child link="wrist"/>
    <origin xyz="0 0 -0.03" rpy="0 0 0"/>
  </joint>
  <!-- index finger: joints 0-3 -->
  <link name="link_0.0">
    <inertial>
      <origin xyz="0 0 0.0082" rpy="0 0 0"/>
      <mass value="0.0119"/>
      <inertia ixx="1.017e-06" ixy="0" ixz="0" iyy="6.477e-07" iyz="0" izz="1.131e-06"/>
    </inertial>
    <collision name="link_0.0_0">
      <origin xyz="0 0 0.0082" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0164"/></geometry>
    </collision>
  </link>
  <joint name="joint_0.0" type="revolute">
    <parent link="base_link"/>
    <child link="link_0.0"/>
    <origin xyz="0 0.0435 -0.001542" rpy="-0.08726646255 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.47" upper="0.47" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_1.0">
    <inertial>
      <origin xyz="0 0 0.027" rpy="0 0 0"/>
      <mass value="0.065"/>
      <inertia ixx="1.989e-05" ixy="0" ixz="0" iyy="1.788e-05" iyz="0" izz="6.177e-06"/>
    </inertial>
    <collision name="link_1.0_0">
      <origin xyz="0 0 0.027" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.054"/></geometry>
    </collision>
  </link>
  <joint name="joint_1.0" type="revolute">
    <parent link="link_0.0"/>
    <child link="link_1.0"/>
    <origin xyz="0 0 0.0164" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.196" upper="1.61" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_2.0">
    <inertial>
      <origin xyz="0 0 0.0192" rpy="0 0 0"/>
      <mass value="0.0355"/>
      <inertia ixx="6.599e-06" ixy="0" ixz="0" iyy="5.499e-06" iyz="0" izz="3.374e-06"/>
    </inertial>
    <collision name="link_2.0_0">
      <origin xyz="0 0 0.0192" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0384"/></geometry>
    </collision>
  </link>
  <joint name="joint_2.0" type="revolute">
    <parent link="link_1.0"/>
    <child link="link_2.0"/>
    <origin xyz="0 0 0.054" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.174" upper="1.709" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_3.0">
    <inertial>
      <origin xyz="0 0 0.0047" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.013e-06" ixy="0" ixz="0" iyy="1.447e-06" iyz="0" izz="1.846e-06"/>
    </inertial>
    <collision name="link_3.0_0">
      <origin xyz="0 0 0.0047" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0269 0.022"/></geometry>
    </collision>
  </link>
  <joint name="joint_3.0" type="revolute">
    <parent link="link_2.0"/>
    <child link="link_3.0"/>
    <origin xyz="0 0 0.0384" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.227" upper="1.618" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_3.0_tip">
    <inertial>
      <origin xyz="0 0 -0.012" rpy="0 0 0"/>
      <mass value="0.0168"/>
      <inertia ixx="9.677e-07" ixy="0" ixz="0" iyy="9.677e-07" iyz="0" izz="9.677e-07"/>
    </inertial>
    <collision name="link_3.0_tip_pad">
      <origin xyz="0 0 -0.012" rpy="0 0 0"/>
      <geometry><sphere radius="0.012"/></geometry>
    </collision>
  </link>
  <joint name="joint_3.0_tip" type="fixed">
    <parent link="link_3.0"/>
    <child link="link_3.0_tip"/>
    <origin xyz="0 0 0.0387" rpy="0 0 0"/>
  </joint>
  <!-- middle finger: joints 4-7 -->
  <link name="link_4.0">
    <inertial>
      <origin xyz="0 0 0.0082" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="4.272e-07" ixy="0" ixz="0" iyy="2.721e-07" iyz="0" izz="4.752e-07"/>
    </inertial>
    <collision name="link_4.0_0">
      <origin xyz="0 0 0.0082" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0164"/></geometry>
    </collision>
  </link>
  <joint name="joint_4.0" type="revolute">
    <parent link="base_link"/>
    <child link="link_4.0"/>
    <origin xyz="0 0 0.0007" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.47" upper="0.47" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_5.0">
    <inertial>
      <origin xyz="0 0 0.027" rpy="0 0 0"/>
      <mass value="0.065"/>
      <inertia ixx="1.989e-05" ixy="0" ixz="0" iyy="1.788e-05" iyz="0" izz="6.177e-06"/>
    </inertial>
    <collision name="link_5.0_0">
      <origin xyz="0 0 0.027" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.054"/></geometry>
    </collision>
  </link>
  <joint name="joint_5.0" type="revolute">
    <parent link="link_4.0"/>
    <child link="link_5.0"/>
    <origin xyz="0 0 0.0164" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.196" upper="1.61" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_6.0">
    <inertial>
      <origin xyz="0 0 0.0192" rpy="0 0 0"/>
      <mass value="0.0355"/>
      <inertia ixx="6.599e-06" ixy="0" ixz="0" iyy="5.499e-06" iyz="0" izz="3.374e-06"/>
    </inertial>
    <collision name="link_6.0_0">
      <origin xyz="0 0 0.0192" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0384"/></geometry>
    </collision>
  </link>
  <joint name="joint_6.0" type="revolute">
    <parent link="link_5.0"/>
    <child link="link_6.0"/>
    <origin xyz="0 0 0.054" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.174" upper="1.709" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_7.0">
    <inertial>
      <origin xyz="0 0 0.0047" rpy="0 0 0"/>
      <mass value="0.0388"/>
      <inertia ixx="3.905e-06" ixy="0" ixz="0" iyy="2.807e-06" iyz="0" izz="3.582e-06"/>
    </inertial>
    <collision name="link_7.0_0">
      <origin xyz="0 0 0.0047" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0269 0.022"/></geometry>
    </collision>
  </link>
  <joint name="joint_7.0" type="revolute">
    <parent link="link_6.0"/>
    <child link="link_7.0"/>
    <origin xyz="0 0 0.0384" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.227" upper="1.618" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_7.0_tip">
    <inertial>
      <origin xyz="0 0 -0.012" rpy="0 0 0"/>
      <mass value="0.0096"/>
      <inertia ixx="5.530e-07" ixy="0" ixz="0" iyy="5.530e-07" iyz="0" izz="5.530e-07"/>
    </inertial>
    <collision name="link_7.0_tip_pad">
      <origin xyz="0 0 -0.012" rpy="0 0 0"/>
      <geometry><sphere radius="0.012"/></geometry>
    </collision>
  </link>
  <joint name="joint_7.0_tip" type="fixed">
    <parent link="link_7.0"/>
    <child link="link_7.0_tip"/>
    <origin xyz="0 0 0.0387" rpy="0 0 0"/>
  </joint>
  <!-- ring finger: joints 8-11 -->
  <link name="link_8.0">
    <inertial>
      <origin xyz="0 0 0.0082" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="4.272e-07" ixy="0" ixz="0" iyy="2.721e-07" iyz="0" izz="4.752e-07"/>
    </inertial>
    <collision name="link_8.0_0">
      <origin xyz="0 0 0.0082" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0164"/></geometry>
    </collision>
  </link>
  <joint name="joint_8.0" type="revolute">
    <parent link="base_link"/>
    <child link="link_8.0"/>
    <origin xyz="0 -0.0435 -0.001542" rpy="0.08726646255 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.47" upper="0.47" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_9.0">
    <inertial>
      <origin xyz="0 0 0.027" rpy="0 0 0"/>
      <mass value="0.065"/>
      <inertia ixx="1.989e-05" ixy="0" ixz="0" iyy="1.788e-05" iyz="0" izz="6.177e-06"/>
    </inertial>
    <collision name="link_9.0_0">
      <origin xyz="0 0 0.027" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.054"/></geometry>
    </collision>
  </link>
  <joint name="joint_9.0" type="revolute">
    <parent link="link_8.0"/>
    <child link="link_9.0"/>
    <origin xyz="0 0 0.0164" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.196" upper="1.61" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_10.0">
    <inertial>
      <origin xyz="0 0 0.0192" rpy="0 0 0"/>
      <mass value="0.0355"/>
      <inertia ixx="6.599e-06" ixy="0" ixz="0" iyy="5.499e-06" iyz="0" izz="3.374e-06"/>
    </inertial>
    <collision name="link_10.0_0">
      <origin xyz="0 0 0.0192" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0384"/></geometry>
    </collision>
  </link>
  <joint name="joint_10.0" type="revolute">
    <parent link="link_9.0"/>
    <child link="link_10.0"/>
    <origin xyz="0 0 0.054" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.174" upper="1.709" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_11.0">
    <inertial>
      <origin xyz="0 0 0.0047" rpy="0 0 0"/>
      <mass value="0.0096"/>
      <inertia ixx="9.661e-07" ixy="0" ixz="0" iyy="6.945e-07" iyz="0" izz="8.862e-07"/>
    </inertial>
    <collision name="link_11.0_0">
      <origin xyz="0 0 0.0047" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0269 0.022"/></geometry>
    </collision>
  </link>
  <joint name="joint_11.0" type="revolute">
    <parent link="link_10.0"/>
    <child link="link_11.0"/>
    <origin xyz="0 0 0.0384" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.227" upper="1.618" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_11.0_tip">
    <inertial>
      <origin xyz="0 0 -0.012" rpy="0 0 0"/>
      <mass value="0.0168"/>
      <inertia ixx="9.677e-07" ixy="0" ixz="0" iyy="9.677e-07" iyz="0" izz="9.677e-07"/>
    </inertial>
    <collision name="link_11.0_tip_pad">
      <origin xyz="0 0 -0.012" rpy="0 0 0"/>
      <geometry><sphere radius="0.012"/></geometry>
    </collision>
  </link>
  <joint name="joint_11.0_tip" type="fixed">
    <parent link="link_11.0"/>
    <child link="link_11.0_tip"/>
    <origin xyz="0 0 0.0387" rpy="0 0 0"/>
  </joint>
  <!-- thumb: joints 12-15 -->
  <link name="link_12.0">
    <inertial>
      <origin xyz="-0.0179 0.009 0.0145" rpy="0 0 0"/>
      <mass value="0.0176"/>
      <inertia ixx="4.732e-06" ixy="0" ixz="0" iyy="4.916e-06" iyz="0" izz="3.575e-06"/>
    </inertial>
    <collision name="link_12.0_0">
      <origin xyz="-0.0179 0.009 0.0145" rpy="0 0 0"/>
      <geometry><box size="0.0358 0.034 0.0455"/></geometry>
    </collision>
  </link>
  <joint name="joint_12.0" type="revolute">
    <parent link="base_link"/>
    <child link="link_12.0"/>
    <origin xyz="-0.0182 0.019333 -0.045987" rpy="0 -1.6580627885 -1.5707963259"/>
    <axis xyz="-1 0 0"/>
    <limit lower="0.263" upper="1.396" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_13.0">
    <inertial>
      <origin xyz="0 0 0.00885" rpy="0 0 0"/>
      <mass value="0.0119"/>
      <inertia ixx="1.061e-06" ixy="0" ixz="0" iyy="6.916e-07" iyz="0" izz="1.131e-06"/>
    </inertial>
    <collision name="link_13.0_0">
      <origin xyz="0 0 0.00885" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0177"/></geometry>
    </collision>
  </link>
  <joint name="joint_13.0" type="revolute">
    <parent link="link_12.0"/>
    <child link="link_13.0"/>
    <origin xyz="-0.027 0.005 0.0399" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.105" upper="1.163" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_14.0">
    <inertial>
      <origin xyz="0 0 0.0257" rpy="0 0 0"/>
      <mass value="0.038"/>
      <inertia ixx="1.076e-05" ixy="0" ixz="0" iyy="9.583e-06" iyz="0" izz="3.611e-06"/>
    </inertial>
    <collision name="link_14.0_0">
      <origin xyz="0 0 0.0257" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0514"/></geometry>
    </collision>
  </link>
  <joint name="joint_14.0" type="revolute">
    <parent link="link_13.0"/>
    <child link="link_14.0"/>
    <origin xyz="0 0 0.0177" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.189" upper="1.644" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_15.0">
    <inertial>
      <origin xyz="0 0 0.01125" rpy="0 0 0"/>
      <mass value="0.0388"/>
      <inertia ixx="7.513e-06" ixy="0" ixz="0" iyy="6.415e-06" iyz="0" izz="3.582e-06"/>
    </inertial>
    <collision name="link_15.0_0">
      <origin xyz="0 0 0.01125" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0269 0.04"/></geometry>
    </collision>
  </link>
  <joint name="joint_15.0" type="revolute">
    <parent link="link_14.0"/>
    <child link="link_15.0"/>
    <origin xyz="0 0 0.0514" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.162" upper="1.719" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_15.0_tip">
    <inertial>
      <origin xyz="0 0 -0.012" rpy="0 0 0"/>
      <mass value="0.0168"/>
      <inertia ixx="9.677e-07" ixy="0" ixz="0" iyy="9.677e-07" iyz="0" izz="9.677e-07"/>
    </inertial>
    <collision name="link_15.0_tip_pad">
      <origin xyz="0 0 -0.012" rpy="0 0 0"/>
      <geometry><sphere radius="0.012"/></geometry>
    </collision>
  </link>
  <joint name="joint_15.0_tip" type="fixed">
    <parent link="link_15.0"/>
    <child link="link_15.0_tip"/>
    <origin xyz="0 0 0.0543" rpy="0 0 0"/>
  </joint>
</robot>
