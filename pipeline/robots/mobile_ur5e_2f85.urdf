<?xml version="1.0"?>
<!--
  Default robot of the study: a mobile manipulator like the paper's Robot 4.0.
  A UR5e arm with a rigidly mounted Robotiq 2F-85 gripper (fingers held open) on a 2x2 KELO ROBILE
  brick base with a rear sensor mast. Meshes resolve from the installed airo-models package
  (package://airo_models/...), never from copies.
  Visual elements are the precise model (FCL ground truth); collision elements are the simplified model
  (airo-models' convex collision meshes and primitives).
  Kinematics of the arm and gripper copied from airo-models' ur5e.urdf and robotiq_2f_85.urdf.
-->
<robot name="mobile_ur5e_2f85">
  <!-- ===== mobile base: four 0.233 m KELO bricks (two wheel bricks, two general bricks) ===== -->
  <link name="base_footprint"/>
  <link name="mobile_base">
    <visual><origin xyz="0.1165 0.1165 0" rpy="0 0 0"/><geometry><mesh filename="package://airo_models/mobile_platforms/kelo_robile/meshes/wheeled_brick_housing.obj"/></geometry></visual>
    <visual><origin xyz="-0.1165 -0.1165 0" rpy="0 0 0"/><geometry><mesh filename="package://airo_models/mobile_platforms/kelo_robile/meshes/wheeled_brick_housing.obj"/></geometry></visual>
    <visual><origin xyz="0.1165 -0.1165 0" rpy="0 0 0"/><geometry><mesh filename="package://airo_models/mobile_platforms/kelo_robile/meshes/general_brick_housing.obj"/></geometry></visual>
    <visual><origin xyz="-0.1165 0.1165 0" rpy="0 0 0"/><geometry><mesh filename="package://airo_models/mobile_platforms/kelo_robile/meshes/general_brick_housing.obj"/></geometry></visual>
    <visual><origin xyz="0.1165 0.1165 0" rpy="0 0 0"/><geometry><mesh filename="package://airo_models/mobile_platforms/kelo_robile/meshes/lid.obj"/></geometry></visual>
    <visual><origin xyz="-0.1165 -0.1165 0" rpy="0 0 0"/><geometry><mesh filename="package://airo_models/mobile_platforms/kelo_robile/meshes/lid.obj"/></geometry></visual>
    <visual><origin xyz="0.1165 -0.1165 0" rpy="0 0 0"/><geometry><mesh filename="package://airo_models/mobile_platforms/kelo_robile/meshes/lid.obj"/></geometry></visual>
    <visual><origin xyz="-0.1165 0.1165 0" rpy="0 0 0"/><geometry><mesh filename="package://airo_models/mobile_platforms/kelo_robile/meshes/lid.obj"/></geometry></visual>
    <collision><origin xyz="0 0 0.1195" rpy="0 0 0"/><geometry><box size="0.466 0.466 0.239"/></geometry></collision>
  </link>
  <joint name="base_footprint-mobile_base" type="fixed">
    <parent link="base_footprint"/><child link="mobile_base"/><origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <!-- rear sensor mast: a primitive in both models -->
  <link name="sensor_mast">
    <visual><origin xyz="0 0 0.35" rpy="0 0 0"/><geometry><box size="0.08 0.08 0.7"/></geometry></visual>
    <collision><origin xyz="0 0 0.35" rpy="0 0 0"/><geometry><box size="0.08 0.08 0.7"/></geometry></collision>
  </link>
  <joint name="mobile_base-sensor_mast" type="fixed">
    <parent link="mobile_base"/><child link="sensor_mast"/><origin xyz="-0.17 0 0.239" rpy="0 0 0"/>
  </joint>

  <!-- ===== UR5e (airo-models arms/ur5e/ur5e.urdf) ===== -->
  <link name="base_link"/>
  <joint name="mobile_base-base_link" type="fixed">
    <parent link="mobile_base"/><child link="base_link"/><origin xyz="0.1165 0 0.239" rpy="0 0 0"/>
  </joint>
  <link name="base_link_inertia">
    <visual><origin rpy="0 0 3.141592653589793" xyz="0 0 0"/><geometry><mesh filename="package://airo_models/arms/ur5e/visual/base_cable_labels.obj"/></geometry></visual>
    <collision><origin rpy="0 0 0" xyz="0.0 0.0 0.012"/><geometry><sphere radius="0.07"/></geometry></collision>
    <collision><origin rpy="0 0 0" xyz="0.0 -0.08 0.02"/><geometry><sphere radius="0.03"/></geometry></collision>
  </link>
  <link name="shoulder_link">
    <visual><origin rpy="0 0 3.141592653589793" xyz="0 0 0"/><geometry><mesh filename="package://airo_models/arms/ur5e/visual/shoulder.obj"/></geometry></visual>
    <collision><origin rpy="0 0 3.141592653589793" xyz="0 0 0"/><geometry><mesh filename="package://airo_models/arms/ur5e/collision/shoulder.obj"/></geometry></collision>
  </link>
  <link name="upper_arm_link">
    <visual><origin rpy="1.5707963267948966 0 -1.5707963267948966" xyz="0 0 0.138"/><geometry><mesh filename="package://airo_models/arms/ur5e/visual/upperarm.obj"/></geometry></visual>
    <collision><origin rpy="1.5707963267948966 0 -1.5707963267948966" xyz="0 0 0.138"/><geometry><mesh filename="package://airo_models/arms/ur5e/collision/upperarm.obj"/></geometry></collision>
  </link>
  <link name="forearm_link">
    <visual><origin rpy="1.5707963267948966 0 -1.5707963267948966" xyz="0 0 0.007"/><geometry><mesh filename="package://airo_models/arms/ur5e/visual/forearm.obj"/></geometry></visual>
    <collision><origin rpy="1.5707963267948966 0 -1.5707963267948966" xyz="0 0 0.007"/><geometry><mesh filename="package://airo_models/arms/ur5e/collision/forearm.obj"/></geometry></collision>
  </link>
  <link name="wrist_1_link">
    <visual><origin rpy="1.5707963267948966 0 0" xyz="0 0 -0.127"/><geometry><mesh filename="package://airo_models/arms/ur5e/visual/wrist1.obj"/></geometry></visual>
    <collision><origin rpy="1.5707963267948966 0 0" xyz="0 0 -0.127"/><geometry><mesh filename="package://airo_models/arms/ur5e/collision/wrist1.obj"/></geometry></collision>
  </link>
  <link name="wrist_2_link">
    <visual><origin rpy="0 0 0" xyz="0 0 -0.0997"/><geometry><mesh filename="package://airo_models/arms/ur5e/visual/wrist2.obj"/></geometry></visual>
    <collision><origin rpy="0 0 0" xyz="0 0 -0.0997"/><geometry><mesh filename="package://airo_models/arms/ur5e/collision/wrist2.obj"/></geometry></collision>
  </link>
  <link name="wrist_3_link">
    <visual><origin rpy="1.5707963267948966 0 0" xyz="0 0 -0.0989"/><geometry><mesh filename="package://airo_models/arms/ur5e/visual/wrist3.obj"/></geometry></visual>
    <collision><origin rpy="1.5707963267948966 0 0" xyz="0 0 -0.0989"/><geometry><mesh filename="package://airo_models/arms/ur5e/collision/wrist3.obj"/></geometry></collision>
  </link>
  <joint name="base_link-base_link_inertia" type="fixed">
    <parent link="base_link"/><child link="base_link_inertia"/><origin rpy="0 0 3.141592653589793" xyz="0 0 0"/>
  </joint>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link_inertia"/><child link="shoulder_link"/><origin rpy="0 0 0" xyz="0 0 0.1625"/>
    <axis xyz="0 0 1"/><limit effort="150.0" lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/><origin rpy="1.570796327 0 0" xyz="0 0 0"/>
    <axis xyz="0 0 1"/><limit effort="150.0" lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/><origin rpy="0 0 0" xyz="-0.425 0 0"/>
    <axis xyz="0 0 1"/><limit effort="150.0" lower="-3.141592653589793" upper="3.141592653589793" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/><origin rpy="0 0 0" xyz="-0.3922 0 0.1333"/>
    <axis xyz="0 0 1"/><limit effort="28.0" lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/><origin rpy="1.570796327 0 0" xyz="0 -0.0997 -2.044881182297852e-11"/>
    <axis xyz="0 0 1"/><limit effort="28.0" lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/><origin rpy="1.570796326589793 3.141592653589793 3.141592653589793" xyz="0 0.0996 -2.042830148012698e-11"/>
    <axis xyz="0 0 1"/><limit effort="28.0" lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793"/>
  </joint>
  <link name="flange"/>
  <joint name="wrist_3-flange" type="fixed">
    <parent link="wrist_3_link"/><child link="flange"/><origin rpy="0 -1.5707963267948966 -1.5707963267948966" xyz="0 0 0"/>
  </joint>
  <link name="tool0"/>
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/><child link="tool0"/><origin rpy="1.5707963267948966 0 1.5707963267948966" xyz="0 0 0"/>
  </joint>

  <!-- ===== Robotiq 2F-85 (airo-models grippers/robotiq_2f_85), rigid: every finger joint fixed open ===== -->
  <link name="gripper_coupling">
    <visual><origin xyz="0 0 0.007" rpy="0 0 0"/><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/visual/robotiq_gripper_coupling.obj" scale="0.001 0.001 0.001"/></geometry></visual>
    <collision><origin xyz="0 0 0.007" rpy="0 0 0"/><geometry><cylinder radius="0.0375" length="0.014"/></geometry></collision>
  </link>
  <joint name="tool0-gripper_coupling" type="fixed">
    <parent link="tool0"/><child link="gripper_coupling"/><origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="gripper_base">
    <visual><origin rpy="0 0 0" xyz="0 0 0"/><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/visual/robotiq_arg2f_85_base_link.obj"/></geometry></visual>
    <collision><origin rpy="0 0 0" xyz="0 0 0"/><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/collision/robotiq_arg2f_base_link.obj"/></geometry></collision>
  </link>
  <joint name="gripper_coupling-gripper_base" type="fixed">
    <parent link="gripper_coupling"/><child link="gripper_base"/><origin xyz="0 0 0.014" rpy="0 0 -1.57"/>
  </joint>
  <link name="left_outer_knuckle">
    <visual><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/visual/robotiq_arg2f_85_outer_knuckle.obj" scale="0.001 0.001 0.001"/></geometry></visual>
    <collision><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/collision/robotiq_arg2f_85_outer_knuckle.obj" scale="0.001 0.001 0.001"/></geometry></collision>
  </link>
  <link name="left_outer_finger">
    <visual><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/visual/robotiq_arg2f_85_outer_finger.obj" scale="0.001 0.001 0.001"/></geometry></visual>
    <collision><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/collision/robotiq_arg2f_85_outer_finger.obj" scale="0.001 0.001 0.001"/></geometry></collision>
  </link>
  <link name="left_inner_finger">
    <visual><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/visual/robotiq_arg2f_85_inner_finger.obj" scale="0.001 0.001 0.001"/></geometry></visual>
    <collision><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/collision/robotiq_arg2f_85_inner_finger.obj" scale="0.001 0.001 0.001"/></geometry></collision>
  </link>
  <link name="left_inner_finger_pad">
    <visual><geometry><box size="0.022 0.00635 0.0375"/></geometry></visual>
    <collision><geometry><box size="0.022 0.00635 0.0375"/></geometry></collision>
  </link>
  <link name="left_inner_knuckle">
    <visual><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/visual/robotiq_arg2f_85_inner_knuckle.obj" scale="0.001 0.001 0.001"/></geometry></visual>
    <collision><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/collision/robotiq_arg2f_85_inner_knuckle.obj" scale="0.001 0.001 0.001"/></geometry></collision>
  </link>
  <link name="right_outer_knuckle">
    <visual><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/visual/robotiq_arg2f_85_outer_knuckle.obj" scale="0.001 0.001 0.001"/></geometry></visual>
    <collision><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/collision/robotiq_arg2f_85_outer_knuckle.obj" scale="0.001 0.001 0.001"/></geometry></collision>
  </link>
  <link name="right_outer_finger">
    <visual><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/visual/robotiq_arg2f_85_outer_finger.obj" scale="0.001 0.001 0.001"/></geometry></visual>
    <collision><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/collision/robotiq_arg2f_85_outer_finger.obj" scale="0.001 0.001 0.001"/></geometry></collision>
  </link>
  <link name="right_inner_finger">
    <visual><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/visual/robotiq_arg2f_85_inner_finger.obj" scale="0.001 0.001 0.001"/></geometry></visual>
    <collision><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/collision/robotiq_arg2f_85_inner_finger.obj" scale="0.001 0.001 0.001"/></geometry></collision>
  </link>
  <link name="right_inner_finger_pad">
    <visual><geometry><box size="0.022 0.00635 0.0375"/></geometry></visual>
    <collision><geometry><box size="0.022 0.00635 0.0375"/></geometry></collision>
  </link>
  <link name="right_inner_knuckle">
    <visual><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/visual/robotiq_arg2f_85_inner_knuckle.obj" scale="0.001 0.001 0.001"/></geometry></visual>
    <collision><geometry><mesh filename="package://airo_models/grippers/robotiq_2f_85/meshes/collision/robotiq_arg2f_85_inner_knuckle.obj" scale="0.001 0.001 0.001"/></geometry></collision>
  </link>
  <joint name="finger_joint" type="fixed">
    <parent link="gripper_base"/><child link="left_outer_knuckle"/><origin rpy="0 0 3.141592653589793" xyz="0 -0.0306011 0.054904"/>
  </joint>
  <joint name="left_outer_finger_joint" type="fixed">
    <parent link="left_outer_knuckle"/><child link="left_outer_finger"/><origin rpy="0 0 0" xyz="0 0.0315 -0.0041"/>
  </joint>
  <joint name="left_inner_knuckle_joint" type="fixed">
    <parent link="gripper_base"/><child link="left_inner_knuckle"/><origin rpy="0 0 3.141592653589793" xyz="0 -0.0127 0.06142"/>
  </joint>
  <joint name="left_inner_finger_joint" type="fixed">
    <parent link="left_outer_finger"/><child link="left_inner_finger"/><origin rpy="0 0 0" xyz="0 0.0061 0.0471"/>
  </joint>
  <joint name="left_inner_finger_pad_joint" type="fixed">
    <parent link="left_inner_finger"/><child link="left_inner_finger_pad"/><origin rpy="0 0 0" xyz="0 -0.0220203446692936 0.03242"/>
  </joint>
  <joint name="right_outer_knuckle_joint" type="fixed">
    <parent link="gripper_base"/><child link="right_outer_knuckle"/><origin rpy="0 0 0" xyz="0 0.0306011 0.054904"/>
  </joint>
  <joint name="right_outer_finger_joint" type="fixed">
    <parent link="right_outer_knuckle"/><child link="right_outer_finger"/><origin rpy="0 0 0" xyz="0 0.0315 -0.0041"/>
  </joint>
  <joint name="right_inner_knuckle_joint" type="fixed">
    <parent link="gripper_base"/><child link="right_inner_knuckle"/><origin rpy="0 0 0.0" xyz="0 0.0127 0.06142"/>
  </joint>
  <joint name="right_inner_finger_joint" type="fixed">
    <parent link="right_outer_finger"/><child link="right_inner_finger"/><origin rpy="0 0 0" xyz="0 0.0061 0.0471"/>
  </joint>
  <joint name="right_inner_finger_pad_joint" type="fixed">
    <parent link="right_inner_finger"/><child link="right_inner_finger_pad"/><origin rpy="0 0 0" xyz="0 -0.0220203446692936 0.03242"/>
  </joint>
</robot>
