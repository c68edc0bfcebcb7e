<?xml version="1.0"?>
<!--
  Elite Robots EC63 ("EC63M" in Tang et al. 2021) for citrus-planner.

  This file is the single source of the arm's kinematics, limits and collision shapes: the
  planner, the validator and the inverse kinematics all read it through Pinocchio.

  Kinematics: the modified (Craig) DH table of docs/equations.md, metres and radians,
  frame i = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i + offset_i) TransZ(d_i):

      i  alpha_{i-1}  a_{i-1}  d_i      offset
      1  0            0        0.140    pi
      2  pi/2         0        0        pi
      3  0            0.270    0        0
      4  0            0.256    0.1035   0
      5  -pi/2        0        0.098    pi
      6  pi/2         0        0.089    pi

  Because RotX/TransX commute, as do RotZ/TransZ, each joint's fixed origin below is
  TransX(a) RotX(alpha) TransZ(d) RotZ(offset), written as xyz + rpy, and the joint turns about
  its local z. At q = 0 the arm lies horizontal along +x at the shoulder height of 0.14 m.

  Limits (ASSUMPTION, to be checked against Elite's EC63 manual for the controller in use):
  position +-360 deg on joints 1, 2, 4, 5, 6 and +-162 deg on the elbow (joint 3), as on the
  EC6x datasheets; velocity 150 deg/s (2.618 rad/s) on joints 1-3 and 180 deg/s
  (3.1416 rad/s) on joints 4-6; effort is the rated torque class of a 3 kg-payload arm
  (60/60/30/10/10/10 N m), used only for documentation, never by the planner.
  Acceleration limits are not a URDF field; they live with the planner's trajectory settings.

  Collision geometry: one capsule per ETS line segment of the arm (Pinocchio reads the
  cylinders named under <collision_checking> as capsules: a segment swept by a sphere of the
  stated radius, the same shape the planner's distance kernel uses), plus the gripper.
  Radii are the housings' half-widths rounded up by about 5 mm:
      base column 0.065, upper arm 0.055, forearm 0.045, elbow offset 0.045,
      wrist 1 0.045, wrist 2 0.045, gripper 0.045 m.

  Tool: the gripper's centre point ("tool" frame) sits 0.150 m along the flange's z axis: the
  centre of a citrus fruit held between the fingers. The gripper capsule covers the flange to
  0.110 m, where a fruit of 0.04 m radius begins; the fruit being picked is the target and is
  never an obstacle.
-->
<robot name="ec63m">
  <link name="base_link">
    <collision name="base_column">
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.14"/></geometry>
    </collision>
    <collision_checking><capsule name="base_column"/></collision_checking>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.14" rpy="0 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="2.6179938779914944" effort="60"/>
  </joint>
  <link name="link1"/>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="2.6179938779914944" effort="60"/>
  </joint>
  <link name="link2">
    <collision name="upper_arm">
      <origin xyz="0.135 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.055" length="0.27"/></geometry>
    </collision>
    <collision_checking><capsule name="upper_arm"/></collision_checking>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.27 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.827433388230814" upper="2.827433388230814" velocity="2.6179938779914944" effort="30"/>
  </joint>
  <link name="link3">
    <collision name="forearm">
      <origin xyz="0.128 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.256"/></geometry>
    </collision>
    <collision name="elbow_offset">
      <origin xyz="0.256 0 0.05175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1035"/></geometry>
    </collision>
    <collision_checking>
      <capsule name="forearm"/>
      <capsule name="elbow_offset"/>
    </collision_checking>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.256 0 0.1035" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="10"/>
  </joint>
  <link name="link4">
    <collision name="wrist1">
      <origin xyz="0 0.049 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.098"/></geometry>
    </collision>
    <collision_checking><capsule name="wrist1"/></collision_checking>
  </link>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0.098 0" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="10"/>
  </joint>
  <link name="link5">
    <collision name="wrist2">
      <origin xyz="0 -0.0445 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.089"/></geometry>
    </collision>
    <collision_checking><capsule name="wrist2"/></collision_checking>
  </link>

  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 -0.089 0" rpy="-1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="10"/>
  </joint>
  <link name="link6">
    <collision name="gripper">
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.11"/></geometry>
    </collision>
    <collision_checking><capsule name="gripper"/></collision_checking>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link6"/>
    <child link="tool"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
