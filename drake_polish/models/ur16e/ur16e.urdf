<?xml version="1.0"?>
<!--
  Universal Robots UR16e for Drake (drake_polish).

  Kinematics: Universal Robots' published UR16e DH parameters (nominal, uncalibrated):
    d1 = 0.1807, a2 = -0.4784, a3 = -0.36, d4 = 0.17415, d5 = 0.11985, d6 = 0.11655 m,
    alpha = [pi/2, 0, 0, pi/2, -pi/2, 0].
  The link frames follow Universal Robots' ROS 2 description (ur_description,
  ur_macro.xacro + config/ur16e/default_kinematics.yaml), so that
    - frame `base`  is the UR controller's base frame (DH frame 0),
    - frame `tool0` is the flange frame the teach pendant reports (DH frame 6),
    - `base_link` is the ROS base_link (rotated pi about z from `base`).
  Dynamics: masses, centres of mass and inertia tensors from ur_description
  config/ur16e/physical_parameters.yaml (each <inertial> origin is that file's *_cog and
  rotation; the tensor is expressed in the rotated inertial frame, as in ur_macro.xacro).
  Limits: config/ur16e/joint_limits.yaml (positions +-2 pi, elbow +-pi; velocities 120 deg/s
  for base and shoulder, 180 deg/s for the others; efforts 330/330/150/54/54/54 N m).
  Reflected rotor inertia: gear ratio 101 (harmonic drive) and a rotor inertia giving
  0.1 kg m^2 reflected at every joint, the armature MuJoCo Menagerie uses for its UR10e/UR5e.
  Universal Robots does not publish rotor inertias; this value is UR-like, not measured.
  It matters for an explicit 500 Hz impedance controller: without it the wrist 3 inertia
  (about 1e-3 kg m^2 plus the tool) makes J M^-1 J^T very stiff.
  Visuals are primitive shapes; the arm has no collision geometry (only the felt wheel and
  the workpiece touch).
-->
<robot name="ur16e" xmlns:drake="http://drake.mit.edu">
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
      <origin xyz="0.0 -0.030 -0.016" rpy="1.570796326794897 0 0"/>
      <mass value="7.369"/>
      <inertia ixx="0.03351" ixy="0.00002" ixz="-0.00001" iyy="0.03374" iyz="0.00374" izz="0.02100"/>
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
      <origin xyz="-0.1764 0.0 0.16" rpy="0 0 0"/>
      <mass value="10.450"/>
      <inertia ixx="0.02796" ixy="-0.00010" ixz="-0.00720" iyy="0.47558" iyz="0.00003" izz="0.47635"/>
    </inertial>
    <visual>
      <origin xyz="-0.2392 0 0.176" rpy="0 1.570796326794897 0"/>
      <geometry><cylinder radius="0.06" length="0.4784"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <visual>
      <origin xyz="-0.4784 0 0.11" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.13"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.166 0.0 0.065" rpy="0 0 0"/>
      <mass value="4.321"/>
      <inertia ixx="0.01091" ixy="0.00006" ixz="0.01012" iyy="0.12060" iyz="0.00001" izz="0.11714"/>
    </inertial>
    <visual>
      <origin xyz="-0.18 0 0.04" rpy="0 1.570796326794897 0"/>
      <geometry><cylinder radius="0.045" length="0.36"/></geometry>
      <material name="ur_grey"/>
    </visual>
  </link>

  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0.0 -0.011 -0.009" rpy="1.570796326794897 0 0"/>
      <mass value="2.180"/>
      <inertia ixx="0.00609" ixy="-0.00001" ixz="0.0" iyy="0.00245" iyz="0.00083" izz="0.00579"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.11"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0.0 0.012 -0.018" rpy="-1.570796326794897 0 0"/>
      <mass value="2.033"/>
      <inertia ixx="0.00389" ixy="-0.00001" ixz="0.0" iyy="0.00219" iyz="-0.00045" izz="0.00363"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.11"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0.0 0.0 -0.044" rpy="0 0 0"/>
      <mass value="0.907"/>
      <inertia ixx="0.00117" ixy="0.0" ixz="0.0" iyy="0.00118" iyz="0.0" izz="0.00084"/>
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

  <!-- Joint origins: ur_description default_kinematics.yaml for the UR16e, which equals the
       DH table above; shoulder_pan includes the base_link -> base_link_inertia rotation. -->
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
    <origin xyz="-0.4784 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="150.0" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.36 0 0.17415" rpy="0 0 0"/>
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
