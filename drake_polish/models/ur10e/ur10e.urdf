<?xml version="1.0"?>
<!--
  Universal Robots UR10e for Drake (drake_polish), in the structure and conventions of
  ../ur16e/ur16e.urdf.

  Kinematics: Universal Robots' published UR10e DH parameters (nominal, uncalibrated):
    d1 = 0.1807, a2 = -0.6127, a3 = -0.57155, d4 = 0.17415, d5 = 0.11985, d6 = 0.11655 m,
    alpha = [pi/2, 0, 0, pi/2, -pi/2, 0].
  The link frames follow Universal Robots' ROS 2 description (ur_description,
  github.com/UniversalRobots/Universal_Robots_ROS2_Description, read at commit 2221ec0f,
  ur_macro.xacro + config/ur10e/default_kinematics.yaml), so that
    - frame `base`  is the UR controller's base frame (DH frame 0),
    - frame `tool0` is the flange frame the teach pendant reports (DH frame 6),
    - `base_link` is the ROS base_link (rotated pi about z from `base`).
  Dynamics: masses (7.369, 13.051, 3.989, 2.1, 1.98, 0.615 kg, Universal Robots' published
  values), centres of mass and inertia tensors from ur_description
  config/ur10e/physical_parameters.yaml (each <inertial> origin is that file's *_cog and
  rotation; the tensor is expressed in the rotated inertial frame, as in ur_macro.xacro).
  Limits: config/ur10e/joint_limits.yaml (positions +-2 pi, elbow +-pi; velocities 120 deg/s
  for base and shoulder, 180 deg/s for the others; efforts 330/330/150/54/54/54 N m).
  Reflected rotor inertia: gear ratio 101 (harmonic drive) and a rotor inertia giving
  0.1 kg m^2 reflected at every joint, the armature MuJoCo Menagerie uses for its UR10e/UR5e.
  Universal Robots does not publish rotor inertias; this value is UR-like, not measured
  (as for the UR16e).
  Visuals are primitive shapes; the UR10e shares the UR16e's joint sizes (same base,
  shoulder and wrists, same d1, d4, d5, d6), so its radii are the UR16e file's with the
  UR10e's longer links (shoulder_offset 0.1762, elbow_offset 0.0393 m from
  physical_parameters.yaml, whose own link radii are marked "FROM UR5 DON'T USE"). The arm
  has no collision geometry (only the felt wheel and the workpiece touch).
-->
<robot name="ur10e" xmlns:drake="http://drake.mit.edu">
  <material name="ur_blue"><color rgba="0.49 0.678 0.8 1"/></material>
  <material name="ur_grey"><color rgba="0.82 0.82 0.82 1"/></material>
  <material name="ur_black"><color rgba="0.1 0.1 0.1 1"/></material>

  <link name="base_link">
    <inertial>
      <!-- physical_parameters.yaml: base_mass 4.0, solid cylinder r 0.075, length 0.038 -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0061063" ixy="0" ixz="0" iyy="0.0061063" iyz="0" izz="0.01125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.09"/></geometry>
      <material name="ur_black"/>
    </visual>
  </link>

  <link name="shoulder_link">
    <inertial>
      <origin xyz="0.021 -0.027 0.0" rpy="1.570796326794897 0 0"/>
      <mass value="7.369"/>
      <inertia ixx="0.03408" ixy="0.00002" ixz="-0.00425" iyy="0.03529" iyz="0.00008" izz="0.02156"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.12"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <visual>
      <origin xyz="0 0.07 0" rpy="1.570796326794897 0 0"/>
      <geometry><cylinder radius="0.075" length="0.14"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.2327 0.0 0.158" rpy="0 0 0"/>
      <mass value="13.051"/>
      <inertia ixx="0.02814" ixy="0.00005" ixz="-0.01561" iyy="0.77068" iyz="0.00002" izz="0.76943"/>
    </inertial>
    <visual>
      <origin xyz="-0.30635 0 0.1762" rpy="0 1.570796326794897 0"/>
      <geometry><cylinder radius="0.06" length="0.6127"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <visual>
      <origin xyz="-0.6127 0 0.108" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.137"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.33155 0.0 0.068" rpy="0 0 0"/>
      <mass value="3.989"/>
      <inertia ixx="0.01014" ixy="0.00008" ixz="0.00916" iyy="0.30928" iyz="0.0" izz="0.30646"/>
    </inertial>
    <visual>
      <origin xyz="-0.285775 0 0.0393" rpy="0 1.570796326794897 0"/>
      <geometry><cylinder radius="0.045" length="0.57155"/></geometry>
      <material name="ur_grey"/>
    </visual>
  </link>

  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0.0 -0.018 0.007" rpy="1.570796326794897 0 0"/>
      <mass value="2.1"/>
      <inertia ixx="0.00296" ixy="-0.00001" ixz="0.0" iyy="0.00222" iyz="-0.00024" izz="0.00258"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.11"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0.0 0.018 -0.007" rpy="-1.570796326794897 0 0"/>
      <mass value="1.98"/>
      <inertia ixx="0.00296" ixy="-0.00001" ixz="0.0" iyy="0.00222" iyz="-0.00024" izz="0.00258"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.11"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0.0 0.0 -0.026" rpy="0 0 0"/>
      <mass value="0.615"/>
      <inertia ixx="0.00040" ixy="0.0" ixz="0.0" iyy="0.00041" iyz="0.0" izz="0.00034"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.04"/></geometry>
      <material name="ur_grey"/>
    </visual>
  </link>

  <!-- The UR controller's base frame (DH frame 0) and the flange (DH frame 6). -->
  <frame name="base" link="base_link" xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  <frame name="flange" link="wrist_3_link" xyz="0 0 0" rpy="0 -1.570796326794897 -1.570796326794897"/>
  <frame name="tool0" link="wrist_3_link" xyz="0 0 0" rpy="0 0 0"/>

  <!-- Joint origins: ur_description default_kinematics.yaml for the UR10e, which equals the
       DH table above (its ~2e-11 m z residues dropped); shoulder_pan includes the
       base_link -> base_link_inertia rotation. -->
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.1807" rpy="0 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="330.0" velocity="2.0943951023931953"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="330.0" velocity="2.0943951023931953"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.6127 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.57155 0 0.17415" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="54.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 -0.11985 0" rpy="1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="54.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0.11655 0" rpy="1.570796326794897 3.141592653589793 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="54.0" velocity="3.141592653589793"/>
  </joint>

  <!-- One actuator per arm joint (Drake creates URDF actuators only from transmissions).
       rotor_inertia * gear_ratio^2 = 0.1 kg m^2 reflected (see the header). -->
  <transmission type="SimpleTransmission" name="shoulder_pan_trans">
    <actuator name="shoulder_pan_motor"><drake:rotor_inertia value="9.802960494069209e-06"/><drake:gear_ratio value="101.0"/></actuator>
    <joint name="shoulder_pan_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission type="SimpleTransmission" name="shoulder_lift_trans">
    <actuator name="shoulder_lift_motor"><drake:rotor_inertia value="9.802960494069209e-06"/><drake:gear_ratio value="101.0"/></actuator>
    <joint name="shoulder_lift_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission type="SimpleTransmission" name="elbow_trans">
    <actuator name="elbow_motor"><drake:rotor_inertia value="9.802960494069209e-06"/><drake:gear_ratio value="101.0"/></actuator>
    <joint name="elbow_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission type="SimpleTransmission" name="wrist_1_trans">
    <actuator name="wrist_1_motor"><drake:rotor_inertia value="9.802960494069209e-06"/><drake:gear_ratio value="101.0"/></actuator>
    <joint name="wrist_1_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission type="SimpleTransmission" name="wrist_2_trans">
    <actuator name="wrist_2_motor"><drake:rotor_inertia value="9.802960494069209e-06"/><drake:gear_ratio value="101.0"/></actuator>
    <joint name="wrist_2_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission type="SimpleTransmission" name="wrist_3_trans">
    <actuator name="wrist_3_motor"><drake:rotor_inertia value="9.802960494069209e-06"/><drake:gear_ratio value="101.0"/></actuator>
    <joint name="wrist_3_joint"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
</robot>
