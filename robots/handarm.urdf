<?xml version="1.0"?>
<!--
  handarm: PUMA 260 arm with the DIST-Hand on its flange (Panin 2002, Sections 3.3.1-3.3.2).

  Frames and names (the tendon TOML beside this file names the chain end links):
    base_link  arm base, frame 0 of the thesis; z up.
    arm_link1..arm_link6  link i frame = joint i frame (z = joint axis), i.e. the standard-DH
               frame i-1 rotated by q_i; the DH row (a, alpha, d) of link i sits in the origin
               of joint i+1.
    flange     DH frame 6 (the end frame of puma260() in handarm-model).
    palm       palm frame p: origin at the centre of the palm's inner face, z_p = palm normal
               (towards the grasp), y_p = towards the three fingers (= flange z), x_p = y_p x z_p.
               tool_joint is the tool offset  t -> p  of (4.55).
    <f>_link1..<f>_link4, <f>_tip  finger f in {thumb, index, middle, ring} (thesis fingers 1-4),
               <f>_tip = fingertip contact-point frame: origin at the centre of the fingertip
               sphere (collision sphere of <f>_tip gives the radius).

  PUMA 260 kinematics: standard DH, (a, alpha, d) in m, rad:
    (0, +pi/2, 0.3302), (0.2032, 0, -0.0635), (0, -pi/2, -0.0635), (0, +pi/2, 0.2032),
    (0, -pi/2, 0), (0, 0, 0.0635)   [MEAM 520 course model].
  PUMA 260 joint ranges: the PUMA 560 ranges of the Robotics Toolbox model (same joint zero
    conventions); velocity and effort limits: CHOSEN for a PUMA 260-sized arm.
  PUMA 260 inertias: no published set exists.  They are the PUMA 560 set of Corke and
    Armstrong-Helouvry (ICRA 1994, as in the Robotics Toolbox), scaled by the length ratio
    s = 0.47: masses x s^3, centres of mass x s, inertias x s^5, expressed in the DH link frames
    and moved here into the URDF link frames.  Two CHOICES: the source gives no mass for link 1
    (it only turns about the fixed axis 1, so only its inertia about that axis, 0.35 kg m^2 x s^5,
    matters): a nominal 1 kg x s^3 at its origin, with the two other principal moments set to half
    the axial one, rounded up in the last digit so that I_xx + I_zz >= I_yy holds exactly
    (URDF consumers that check it exactly refuse a tensor short by round-off); and the offset of the link-2 centre of mass along
    joint axis 2 is mirrored (z -> -z) because this model's shoulder offsets d2, d3 are negative;
    and link 3's published moments (0.066, 0.086, 0.0125) break the triangle inequality
    I_xx + I_zz >= I_yy that every real body obeys, so I_zz is raised to 0.0205.

  DIST-Hand: the real link sizes and masses are unpublished; everything below is CHOSEN, of
    human size: joint-1 link 12 mm, phalanges 45 / 28 / 22 mm (joint 4 to the fingertip-sphere
    centre), fingertip sphere radius 8 mm, phalanx masses 4 / 15 / 9 / 7 g (rods of radius 8 mm),
    palm with motor box 0.40 kg (box 90 x 100 x 20 mm).
  Structure (3.3.1): four identical fingers; joint 1 axis = palm normal, joints 2-4 parallel to each
    other and orthogonal to joint 1; positive joints 2-4 flex the finger towards +z_p.
    Three fingers on the upper edge of the palm (y_p = +45 mm), the thumb opposed on the lower
    edge (y_p = -45 mm), all knuckles 10 mm above the palm face.
  Zero posture q = 0 (3.3.1), put into the joint origins:
    thumb:   joint 1 at -45 deg from its support (the support points at 135 deg in the palm plane,
             so link 1 points along +y_p, across the palm towards the fingers), joint 2 aligned,
             joints 3, 4 at +45 deg;
    fingers: joint 1 aligned (link 1 along +y_p), joints 2, 3, 4 at +45 deg.
  Finger limits are about that zero posture (about +-45 deg on joints 2-4, i.e. 0..90 deg of
    flexion where the zero is at 45 deg), CHOSEN.
-->
<robot name="handarm">
  <link name="base_link">
    <!-- pedestal: fixed to the world, its inertia never enters the dynamics -->
    <inertial>
      <origin xyz="0.0 0.0 0.15" rpy="0.0 0.0 0.0"/>
      <mass value="10.0"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.05"/>
    </inertial>
  </link>
  <link name="arm_link1">
    <!-- PUMA 560 link 1: I_yy = 0.35 (axis 1); mass and the other moments chosen, see top -->
    <inertial>
      <origin xyz="0.0 0.0 0.3302" rpy="1.570796326795 0.0 0.0"/>
      <mass value="0.103823"/>
      <inertia ixx="0.004013537623" ixy="0" ixz="0" iyy="0.008027075245" iyz="0" izz="0.004013537623"/>
    </inertial>
  </link>
  <link name="arm_link2">
    <!-- PUMA 560 link 2: m = 17.4 kg, r = (-0.3638, 0.006, 0.2275) m, I = (0.13, 0.524, 0.539) kg m^2, scaled (z of r mirrored, see top) -->
    <inertial>
      <origin xyz="0.032214 0.00282 -0.170425" rpy="0.0 0.0 0.0"/>
      <mass value="1.8065202"/>
      <inertia ixx="0.002981485091" ixy="0" ixz="0" iyy="0.012017678367" iyz="0" izz="0.012361695877"/>
    </inertial>
  </link>
  <link name="arm_link3">
    <!-- PUMA 560 link 3: m = 4.8 kg, r = (-0.0203, -0.0141, 0.07) m, I = (0.066, 0.086, 0.0205) kg m^2, scaled (I_zz raised from 0.0125, see top) -->
    <inertial>
      <origin xyz="-0.009541 0.0329 -0.056873" rpy="-1.570796326795 0.0 0.0"/>
      <mass value="0.4983504"/>
      <inertia ixx="0.001513677046" ixy="0" ixz="0" iyy="0.00197236706" iyz="0" izz="0.000470157264"/>
    </inertial>
  </link>
  <link name="arm_link4">
    <!-- PUMA 560 link 4: m = 0.82 kg, r = (0, 0.019, 0) m, I = (0.0018, 0.0013, 0.0018) kg m^2, scaled -->
    <inertial>
      <origin xyz="0.0 0.0 0.21213" rpy="1.570796326795 0.0 0.0"/>
      <mass value="0.08513486"/>
      <inertia ixx="4.1282101e-05" ixy="0" ixz="0" iyy="2.9814851e-05" iyz="0" izz="4.1282101e-05"/>
    </inertial>
  </link>
  <link name="arm_link5">
    <!-- PUMA 560 link 5: m = 0.34 kg, r = (0, 0, 0) m, I = (0.0003, 0.0004, 0.0003) kg m^2, scaled -->
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="-1.570796326795 0.0 0.0"/>
      <mass value="0.03529982"/>
      <inertia ixx="6.88035e-06" ixy="0" ixz="0" iyy="9.1738e-06" iyz="0" izz="6.88035e-06"/>
    </inertial>
  </link>
  <link name="arm_link6">
    <!-- PUMA 560 link 6: m = 0.09 kg, r = (0, 0, 0.032) m, I = (0.00015, 0.00015, 4e-05) kg m^2, scaled -->
    <inertial>
      <origin xyz="0.0 0.0 0.07854" rpy="0.0 0.0 0.0"/>
      <mass value="0.00934407"/>
      <inertia ixx="3.440175e-06" ixy="0" ixz="0" iyy="3.440175e-06" iyz="0" izz="9.1738e-07"/>
    </inertial>
  </link>
  <joint name="arm_joint1" type="revolute">
    <parent link="base_link"/>
    <child link="arm_link1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.792526803191" upper="2.792526803191" velocity="2.0" effort="20.0"/>
  </joint>
  <joint name="arm_joint2" type="revolute">
    <parent link="arm_link1"/>
    <child link="arm_link2"/>
    <origin xyz="0.0 0.0 0.3302" rpy="1.570796326795 0.0 0.0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.785398163397" upper="3.926990816987" velocity="2.0" effort="40.0"/>
  </joint>
  <joint name="arm_joint3" type="revolute">
    <parent link="arm_link2"/>
    <child link="arm_link3"/>
    <origin xyz="0.2032 0.0 -0.0635" rpy="0.0 0.0 0.0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.926990816987" upper="0.785398163397" velocity="2.0" effort="20.0"/>
  </joint>
  <joint name="arm_joint4" type="revolute">
    <parent link="arm_link3"/>
    <child link="arm_link4"/>
    <origin xyz="0.0 0.0 -0.0635" rpy="-1.570796326795 0.0 0.0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.919862177194" upper="2.96705972839" velocity="3.0" effort="5.0"/>
  </joint>
  <joint name="arm_joint5" type="revolute">
    <parent link="arm_link4"/>
    <child link="arm_link5"/>
    <origin xyz="0.0 0.0 0.2032" rpy="1.570796326795 0.0 0.0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.745329251994" upper="1.745329251994" velocity="3.0" effort="5.0"/>
  </joint>
  <joint name="arm_joint6" type="revolute">
    <parent link="arm_link5"/>
    <child link="arm_link6"/>
    <origin xyz="0.0 0.0 0.0" rpy="-1.570796326795 0.0 0.0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.642575810305" upper="4.642575810305" velocity="3.0" effort="5.0"/>
  </joint>
  <link name="flange"/>
  <joint name="flange_joint" type="fixed">
    <!-- last DH row: Tz(0.0635) -->
    <parent link="arm_link6"/>
    <child link="flange"/>
    <origin xyz="0 0 0.0635" rpy="0 0 0"/>
  </joint>
  <link name="palm">
    <!-- palm plate with the motor box: 0.40 kg box 90 x 100 x 20 mm below the palm face, chosen -->
    <inertial>
      <origin xyz="0.0 0.0 -0.01" rpy="0.0 0.0 0.0"/>
      <mass value="0.4"/>
      <inertia ixx="0.000346666667" ixy="0" ixz="0" iyy="0.000283333333" iyz="0" izz="0.000603333333"/>
    </inertial>
    <visual><origin xyz="0 0 -0.01" rpy="0 0 0"/><geometry><box size="0.09 0.1 0.02"/></geometry></visual>
    <collision><origin xyz="0 0 -0.01" rpy="0 0 0"/><geometry><box size="0.09 0.1 0.02"/></geometry></collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <!-- tool offset (4.55): palm frame 80 mm out along the flange z; z_p = x_flange, y_p = z_flange -->
    <parent link="flange"/>
    <child link="palm"/>
    <origin xyz="0 0 0.08" rpy="1.570796326795 0 1.570796326795"/>
  </joint>
  <!-- finger 1 of the thesis: thumb -->
  <link name="thumb_link1">
    <inertial>
      <origin xyz="0.006 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.004"/>
      <inertia ixx="1.28e-07" ixy="0" ixz="0" iyy="1.12e-07" iyz="0" izz="1.12e-07"/>
    </inertial>
    <visual><origin xyz="0.006 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.012"/></geometry></visual>
  </link>
  <link name="thumb_link2">
    <inertial>
      <origin xyz="0.0225 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.015"/>
      <inertia ixx="4.8e-07" ixy="0" ixz="0" iyy="2.77125e-06" iyz="0" izz="2.77125e-06"/>
    </inertial>
    <visual><origin xyz="0.0225 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.045"/></geometry></visual>
  </link>
  <link name="thumb_link3">
    <inertial>
      <origin xyz="0.014 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.009"/>
      <inertia ixx="2.88e-07" ixy="0" ixz="0" iyy="7.32e-07" iyz="0" izz="7.32e-07"/>
    </inertial>
    <visual><origin xyz="0.014 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.028"/></geometry></visual>
  </link>
  <link name="thumb_link4">
    <inertial>
      <origin xyz="0.011 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.007"/>
      <inertia ixx="2.24e-07" ixy="0" ixz="0" iyy="3.94333e-07" iyz="0" izz="3.94333e-07"/>
    </inertial>
    <visual><origin xyz="0.011 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.022"/></geometry></visual>
  </link>
  <link name="thumb_tip">
    <!-- fingertip contact-point frame at the sphere centre; massless (the sphere is in link 4) -->
    <visual><geometry><sphere radius="0.008"/></geometry></visual>
    <collision><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="thumb_joint1" type="revolute">
    <!-- support at 135 deg, joint-1 zero at -45 deg from it: link 1 along +y_p -->
    <parent link="palm"/>
    <child link="thumb_link1"/>
    <origin xyz="0.0 -0.045 0.01" rpy="0.0 0.0 1.570796326795"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.6" upper="0.6" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="thumb_joint2" type="revolute">
    <!-- zero posture: aligned with link 1 -->
    <parent link="thumb_link1"/>
    <child link="thumb_link2"/>
    <origin xyz="0.012 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.6" upper="0.9" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="thumb_joint3" type="revolute">
    <!-- zero posture: +45 deg flexion from alignment -->
    <parent link="thumb_link2"/>
    <child link="thumb_link3"/>
    <origin xyz="0.045 0.0 0.0" rpy="0.0 -0.785398163397 0.0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.7854" upper="0.7854" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="thumb_joint4" type="revolute">
    <!-- zero posture: +45 deg flexion from alignment -->
    <parent link="thumb_link3"/>
    <child link="thumb_link4"/>
    <origin xyz="0.028 0.0 0.0" rpy="0.0 -0.785398163397 0.0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.7854" upper="0.7854" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="thumb_tip_joint" type="fixed">
    <parent link="thumb_link4"/>
    <child link="thumb_tip"/>
    <origin xyz="0.022 0 0" rpy="0 0 0"/>
  </joint>
  <!-- finger 2 of the thesis: index -->
  <link name="index_link1">
    <inertial>
      <origin xyz="0.006 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.004"/>
      <inertia ixx="1.28e-07" ixy="0" ixz="0" iyy="1.12e-07" iyz="0" izz="1.12e-07"/>
    </inertial>
    <visual><origin xyz="0.006 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.012"/></geometry></visual>
  </link>
  <link name="index_link2">
    <inertial>
      <origin xyz="0.0225 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.015"/>
      <inertia ixx="4.8e-07" ixy="0" ixz="0" iyy="2.77125e-06" iyz="0" izz="2.77125e-06"/>
    </inertial>
    <visual><origin xyz="0.0225 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.045"/></geometry></visual>
  </link>
  <link name="index_link3">
    <inertial>
      <origin xyz="0.014 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.009"/>
      <inertia ixx="2.88e-07" ixy="0" ixz="0" iyy="7.32e-07" iyz="0" izz="7.32e-07"/>
    </inertial>
    <visual><origin xyz="0.014 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.028"/></geometry></visual>
  </link>
  <link name="index_link4">
    <inertial>
      <origin xyz="0.011 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.007"/>
      <inertia ixx="2.24e-07" ixy="0" ixz="0" iyy="3.94333e-07" iyz="0" izz="3.94333e-07"/>
    </inertial>
    <visual><origin xyz="0.011 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.022"/></geometry></visual>
  </link>
  <link name="index_tip">
    <!-- fingertip contact-point frame at the sphere centre; massless (the sphere is in link 4) -->
    <visual><geometry><sphere radius="0.008"/></geometry></visual>
    <collision><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="index_joint1" type="revolute">
    <!-- link 1 aligned with its support, along +y_p -->
    <parent link="palm"/>
    <child link="index_link1"/>
    <origin xyz="-0.025 0.045 0.01" rpy="0.0 0.0 1.570796326795"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="index_joint2" type="revolute">
    <!-- zero posture: +45 deg flexion from alignment -->
    <parent link="index_link1"/>
    <child link="index_link2"/>
    <origin xyz="0.012 0.0 0.0" rpy="0.0 -0.785398163397 0.0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.7854" upper="0.7854" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="index_joint3" type="revolute">
    <!-- zero posture: +45 deg flexion from alignment -->
    <parent link="index_link2"/>
    <child link="index_link3"/>
    <origin xyz="0.045 0.0 0.0" rpy="0.0 -0.785398163397 0.0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.7854" upper="0.7854" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="index_joint4" type="revolute">
    <!-- zero posture: +45 deg flexion from alignment -->
    <parent link="index_link3"/>
    <child link="index_link4"/>
    <origin xyz="0.028 0.0 0.0" rpy="0.0 -0.785398163397 0.0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.7854" upper="0.7854" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="index_tip_joint" type="fixed">
    <parent link="index_link4"/>
    <child link="index_tip"/>
    <origin xyz="0.022 0 0" rpy="0 0 0"/>
  </joint>
  <!-- finger 3 of the thesis: middle -->
  <link name="middle_link1">
    <inertial>
      <origin xyz="0.006 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.004"/>
      <inertia ixx="1.28e-07" ixy="0" ixz="0" iyy="1.12e-07" iyz="0" izz="1.12e-07"/>
    </inertial>
    <visual><origin xyz="0.006 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.012"/></geometry></visual>
  </link>
  <link name="middle_link2">
    <inertial>
      <origin xyz="0.0225 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.015"/>
      <inertia ixx="4.8e-07" ixy="0" ixz="0" iyy="2.77125e-06" iyz="0" izz="2.77125e-06"/>
    </inertial>
    <visual><origin xyz="0.0225 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.045"/></geometry></visual>
  </link>
  <link name="middle_link3">
    <inertial>
      <origin xyz="0.014 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.009"/>
      <inertia ixx="2.88e-07" ixy="0" ixz="0" iyy="7.32e-07" iyz="0" izz="7.32e-07"/>
    </inertial>
    <visual><origin xyz="0.014 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.028"/></geometry></visual>
  </link>
  <link name="middle_link4">
    <inertial>
      <origin xyz="0.011 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.007"/>
      <inertia ixx="2.24e-07" ixy="0" ixz="0" iyy="3.94333e-07" iyz="0" izz="3.94333e-07"/>
    </inertial>
    <visual><origin xyz="0.011 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.022"/></geometry></visual>
  </link>
  <link name="middle_tip">
    <!-- fingertip contact-point frame at the sphere centre; massless (the sphere is in link 4) -->
    <visual><geometry><sphere radius="0.008"/></geometry></visual>
    <collision><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="middle_joint1" type="revolute">
    <!-- link 1 aligned with its support, along +y_p -->
    <parent link="palm"/>
    <child link="middle_link1"/>
    <origin xyz="0.0 0.045 0.01" rpy="0.0 0.0 1.570796326795"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="middle_joint2" type="revolute">
    <!-- zero posture: +45 deg flexion from alignment -->
    <parent link="middle_link1"/>
    <child link="middle_link2"/>
    <origin xyz="0.012 0.0 0.0" rpy="0.0 -0.785398163397 0.0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.7854" upper="0.7854" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="middle_joint3" type="revolute">
    <!-- zero posture: +45 deg flexion from alignment -->
    <parent link="middle_link2"/>
    <child link="middle_link3"/>
    <origin xyz="0.045 0.0 0.0" rpy="0.0 -0.785398163397 0.0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.7854" upper="0.7854" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="middle_joint4" type="revolute">
    <!-- zero posture: +45 deg flexion from alignment -->
    <parent link="middle_link3"/>
    <child link="middle_link4"/>
    <origin xyz="0.028 0.0 0.0" rpy="0.0 -0.785398163397 0.0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.7854" upper="0.7854" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="middle_tip_joint" type="fixed">
    <parent link="middle_link4"/>
    <child link="middle_tip"/>
    <origin xyz="0.022 0 0" rpy="0 0 0"/>
  </joint>
  <!-- finger 4 of the thesis: ring -->
  <link name="ring_link1">
    <inertial>
      <origin xyz="0.006 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.004"/>
      <inertia ixx="1.28e-07" ixy="0" ixz="0" iyy="1.12e-07" iyz="0" izz="1.12e-07"/>
    </inertial>
    <visual><origin xyz="0.006 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.012"/></geometry></visual>
  </link>
  <link name="ring_link2">
    <inertial>
      <origin xyz="0.0225 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.015"/>
      <inertia ixx="4.8e-07" ixy="0" ixz="0" iyy="2.77125e-06" iyz="0" izz="2.77125e-06"/>
    </inertial>
    <visual><origin xyz="0.0225 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.045"/></geometry></visual>
  </link>
  <link name="ring_link3">
    <inertial>
      <origin xyz="0.014 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.009"/>
      <inertia ixx="2.88e-07" ixy="0" ixz="0" iyy="7.32e-07" iyz="0" izz="7.32e-07"/>
    </inertial>
    <visual><origin xyz="0.014 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.028"/></geometry></visual>
  </link>
  <link name="ring_link4">
    <inertial>
      <origin xyz="0.011 0.0 0.0" rpy="0.0 0.0 0.0"/>
      <mass value="0.007"/>
      <inertia ixx="2.24e-07" ixy="0" ixz="0" iyy="3.94333e-07" iyz="0" izz="3.94333e-07"/>
    </inertial>
    <visual><origin xyz="0.011 0 0" rpy="0 1.570796326795 0"/><geometry><cylinder radius="0.007" length="0.022"/></geometry></visual>
  </link>
  <link name="ring_tip">
    <!-- fingertip contact-point frame at the sphere centre; massless (the sphere is in link 4) -->
    <visual><geometry><sphere radius="0.008"/></geometry></visual>
    <collision><geometry><sphere radius="0.008"/></geometry></collision>
  </link>
  <joint name="ring_joint1" type="revolute">
    <!-- link 1 aligned with its support, along +y_p -->
    <parent link="palm"/>
    <child link="ring_link1"/>
    <origin xyz="0.025 0.045 0.01" rpy="0.0 0.0 1.570796326795"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="ring_joint2" type="revolute">
    <!-- zero posture: +45 deg flexion from alignment -->
    <parent link="ring_link1"/>
    <child link="ring_link2"/>
    <origin xyz="0.012 0.0 0.0" rpy="0.0 -0.785398163397 0.0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.7854" upper="0.7854" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="ring_joint3" type="revolute">
    <!-- zero posture: +45 deg flexion from alignment -->
    <parent link="ring_link2"/>
    <child link="ring_link3"/>
    <origin xyz="0.045 0.0 0.0" rpy="0.0 -0.785398163397 0.0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.7854" upper="0.7854" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="ring_joint4" type="revolute">
    <!-- zero posture: +45 deg flexion from alignment -->
    <parent link="ring_link3"/>
    <child link="ring_link4"/>
    <origin xyz="0.028 0.0 0.0" rpy="0.0 -0.785398163397 0.0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.7854" upper="0.7854" velocity="4.0" effort="0.15"/>
  </joint>
  <joint name="ring_tip_joint" type="fixed">
    <parent link="ring_link4"/>
    <child link="ring_tip"/>
    <origin xyz="0.022 0 0" rpy="0 0 0"/>
  </joint>
</robot>
