<?xml version="1.0"?>
<!--
  Universal Robots UR5e for Drake (drake_polish), in the structure and conventions of
  ../ur16e/ur16e.urdf.

  Kinematics: Universal Robots' published UR5e DH parameters (nominal, uncalibrated):
    d1 = 0.1625, a2 = -0.425, a3 = -0.3922, d4 = 0.1333, d5 = 0.0997, d6 = 0.0996 m,
    alpha = [pi/2, 0, 0, pi/2, -pi/2, 0].
  The link frames follow Universal Robots' ROS 2 description (ur_description,
  github.com/UniversalRobots/Universal_Robots_ROS2_Description, read at commit 2221ec0f,
  ur_macro.xacro + config/ur5e/default_kinematics.yaml), so that
    - frame `base`  is the UR controller's base frame (DH frame 0),
    - frame `tool0` is the flange frame the teach pendant reports (DH frame 6),
    - `base_link` is the ROS base_link (rotated pi about z from `base`).
  Dynamics: masses (3.761, 8.058, 2.846, 1.37, 1.3, 0.365 kg, Universal Robots' published
  values), centres of mass and inertia tensors from ur_description
  config/ur5e/physical_parameters.yaml (each <inertial> origin is that file's *_cog and
  rotation; the tensor is expressed in the rotated inertial frame, as in ur_macro.xacro).
  Unlike the UR10e's and UR16e's, that file's UR5e tensors are not CAD values: they are
  "generated using cylinder approximation" (its comment; upper arm and forearm rotated
  pi/2 about y so the cylinder axis lies along the link). No better published tensor was
  found; they are used as given (MuJoCo Menagerie's UR5e uses the same diagonal values,
  the forearm's within 0.1 %).
  Limits: config/ur5e/joint_limits.yaml (positions +-2 pi, elbow +-pi; velocities 180 deg/s
  at every joint; efforts 150/150/150/28/28/28 N m).
  Reflected rotor inertia: gear ratio 101 (harmonic drive) and a rotor inertia giving
  0.1 kg m^2 reflected at every joint, the armature MuJoCo Menagerie's UR5e uses
  (universal_robots_ur5e/ur5e.xml). Universal Robots does not publish rotor inertias; this
  value is UR-like, not measured (as for the UR16e).
  Visuals are primitive shapes sized from physical_parameters.yaml (radii: shoulder and
  elbow 0.060, upper arm 0.054, forearm 0.040, wrist 0.045 m; shoulder_offset 0.138,
  elbow_offset 0.007 m; base r 0.06, length 0.05); the arm has no collision geometry (only
  the felt wheel and the workpiece touch).
-->
<robot name="ur5e" xmlns:drake="http://drake.mit.edu">
  <material name="ur_blue"><color rgba="0.49 0.678 0.8 1"/></material>
  <material name="ur_grey"><color rgba="0.82 0.82 0.82 1"/></material>
  <material name="ur_black"><color rgba="0.1 0.1 0.1 1"/></material>

  <link name="base_link">
    <inertial>
      <!-- physical_parameters.yaml: base_mass 4.0, solid cylinder r 0.06, length 0.05 -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0044333" ixy="0" ixz="0" iyy="0.0044333" iyz="0" izz="0.0072"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.08"/></geometry>
      <material name="ur_black"/>
    </visual>
  </link>

  <link name="shoulder_link">
    <inertial>
      <origin xyz="0.0 -0.00193 -0.02561" rpy="0 0 0"/>
      <mass value="3.761"/>
      <inertia ixx="0.0102675" ixy="0" ixz="0" iyy="0.0102675" iyz="0" izz="0.00666"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.11"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <visual>
      <origin xyz="0 0.055 0" rpy="1.570796326794897 0 0"/>
      <geometry><cylinder radius="0.06" length="0.11"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.2125 0.0 0.11336" rpy="0 1.570796326794897 0"/>
      <mass value="8.058"/>
      <inertia ixx="0.13388583541666665" ixy="0" ixz="0" iyy="0.13388583541666665" iyz="0" izz="0.0151074"/>
    </inertial>
    <visual>
      <origin xyz="-0.2125 0 0.138" rpy="0 1.570796326794897 0"/>
      <geometry><cylinder radius="0.054" length="0.425"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <visual>
      <origin xyz="-0.425 0 0.0725" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.131"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.2422 0.0 0.0265" rpy="0 1.570796326794897 0"/>
      <mass value="2.846"/>
      <inertia ixx="0.03120936758333333" ixy="0" ixz="0" iyy="0.03120936758333333" iyz="0" izz="0.004095"/>
    </inertial>
    <visual>
      <origin xyz="-0.1961 0 0.007" rpy="0 1.570796326794897 0"/>
      <geometry><cylinder radius="0.04" length="0.3922"/></geometry>
      <material name="ur_grey"/>
    </visual>
  </link>

  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0.0 -0.01634 -0.0018" rpy="0 0 0"/>
      <mass value="1.37"/>
      <inertia ixx="0.0025599" ixy="0" ixz="0" iyy="0.0025599" iyz="0" izz="0.0021942"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.09"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0.0 0.01634 -0.0018" rpy="0 0 0"/>
      <mass value="1.3"/>
      <inertia ixx="0.0025599" ixy="0" ixz="0" iyy="0.0025599" iyz="0" izz="0.0021942"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.09"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0.0 0.0 -0.001159" rpy="0 0 0"/>
      <mass value="0.365"/>
      <inertia ixx="9.890414008333333e-05" ixy="0" ixz="0" iyy="9.890414008333333e-05" iyz="0" izz="0.0001321171875"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.03"/></geometry>
      <material name="ur_grey"/>
    </visual>
  </link>

  <!-- The UR controller's base frame (DH frame 0) and the flange (DH frame 6). -->
  <frame name="base" link="base_link" xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  <frame name="flange" link="wrist_3_link" xyz="0 0 0" rpy="0 -1.570796326794897 -1.570796326794897"/>
  <frame name="tool0" link="wrist_3_link" xyz="0 0 0" rpy="0 0 0"/>

  <!-- Joint origins: ur_description default_kinematics.yaml for the UR5e, which equals the
       DH table above (its ~2e-11 m z residues dropped); shoulder_pan includes the
       base_link -> base_link_inertia rotation. -->
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.1625" rpy="0 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0.1333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 -0.0997 0" rpy="1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0.0996 0" rpy="1.570796326794897 3.141592653589793 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28.0" velocity="3.141592653589793"/>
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
