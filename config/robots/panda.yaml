# Franka Panda with a tray held between its fingers.
# Every component (Pinocchio kinematics, batched torch kinematics, the MuJoCo scene, the MPC
# limits and the safety filter) reads this one profile, so they cannot drift apart.
robot:
  name: panda
  # Empty: the Panda URDF of the PyPI package example-robot-data
  # (robots/panda_description/urdf/panda.urdf). A path (relative to this file) overrides it.
  urdf: ""
  # Link and joint names below are written without a prefix. urdf_prefix is the one the URDF file
  # uses; arm_prefix the one the robot publishes (joint_states, trajectories, frames): the URDF's
  # names are renamed from urdf_prefix to arm_prefix (a node's `arm_prefix` parameter overrides it).
  urdf_prefix: panda_
  arm_prefix: panda_
  joint_names: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]
  base_frame: link0                # the world frame of goals and /sim/tray_pose
  # Locked (not actuated) joints and their values [m]: the fingers clamp the tray.
  locked_joints: {finger_joint1: 0.005, finger_joint2: 0.005}
  meshes: true                     # the URDF's STL meshes resolve (example-robot-data ships them)

tray:
  # The tray frame: origin at the centre of the tray's top surface, z its outward normal.
  # The plate lies in the hand's x-z plane, clamped by the fingers; its normal is -y of
  # the hand and its x axis points out of the gripper along the hand's z axis.
  parent_frame: hand
  xyz: [0.0, -0.005, 0.20]          #: [m] tray-surface centre in the parent frame
  # Rotation parent <- tray as a 3x3 matrix, rows of the parent frame.
  rotation: [[0.0, -1.0, 0.0],
             [0.0, 0.0, -1.0],
             [1.0, 0.0, 0.0]]
  size: [0.25, 0.25, 0.01]          #: [m] full extents of the plate (x, y, thickness)
  mass: 0.3                         #: [kg]

limits:
  # Franka Panda datasheet. Position limits come from the URDF.
  velocity: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]          #: [rad/s]
  acceleration: [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]           #: [rad/s^2]
  jerk: [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]  #: [rad/s^3]
  torque: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]                 #: [N m]
  cartesian_linear_velocity: 1.7          #: [m/s]
  cartesian_linear_acceleration: 13.0     #: [m/s^2]
  cartesian_angular_velocity: 2.5         #: [rad/s]

# Start configurations [rad] with a level tray (found by IK, kept far from joint limits and
# singularities; a test checks both). center: tray at (0.50, 0.00, 0.45) m; left: tray at
# (0.25, 0.45, 0.40) m, the paper's "start near the left of the reachable workspace".
home:
  center: [-0.55865, 0.20786, -0.07712, -1.90731, 1.24409, 1.06036, 0.15078]
  left: [0.03068, 0.38797, 0.50461, -1.83776, 1.07909, 1.20007, 0.13599]
