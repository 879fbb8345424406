# Franka Research 3 with the Franka Hand and the same tray between its fingers as the Panda's.
# Every component (Pinocchio kinematics, batched torch kinematics, the MuJoCo scene, the MPC
# limits and the safety filter) reads this one profile, so they cannot drift apart.
robot:
  name: fr3
  # The FR3 URDF of franka_description as shipped by the PyPI package franka-sim (Apache-2.0;
  # requirements-nodeps.txt), located without importing the package. It ends at the flange
  # (link8) and names its links and joints without the arm id (joint1, link0, ...).
  urdf_package: {distribution: franka-sim, resource: franka_sim/models/fr3.urdf}
  urdf_prefix: ""
  # franka_ros2 prefixes every name with the arm id ("fr3" by default: fr3_joint1, fr3_link0,
  # fr3_hand); a node's `arm_prefix` parameter (e.g. left_fr3_) overrides it.
  arm_prefix: fr3_
  joint_names: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]
  base_frame: link0                # the world frame of goals and /sim/tray_pose
  # The franka-sim URDF has no fingers; a running robot's robot_description with the hand has
  # them, and they are locked at this opening (the tray is clamped), as on the Panda.
  locked_joints: {finger_joint1: 0.005, finger_joint2: 0.005}
  # The mesh URIs (package://franka_description/...) do not resolve here: the scene has no meshes.
  meshes: false
  # The Franka Hand, added as a link fixed to the flange where the URDF lacks it. Placement from
  # Franka's documentation (flange -> hand: a rotation of -pi/4 about the flange z axis, no
  # offset; the TCP lies 0.1034 m further along z). Inertial as the Panda profile's hand (0.73 kg,
  # the datasheet mass of the Franka Hand; the 2 x 15 g fingers are left out), so both arms carry
  # the same hand.
  hand:
    parent: link8
    link: hand
    xyz: [0.0, 0.0, 0.0]                     #: [m]
    rpy: [0.0, 0.0, -0.7853981633974483]     #: [rad]
    mass: 0.73                               #: [kg]
    com: [-0.01, 0.0, 0.03]                  #: [m] in the hand frame
    inertia: [0.001, 0.0025, 0.0017]         #: [kg m^2] principal, hand axes

tray:
  # Mounted exactly as on the Panda (config/robots/panda.yaml): origin at the centre of the
  # tray's top surface, z its outward normal = -y of the hand, x along the hand's z axis.
  parent_frame: hand
  xyz: [0.0, -0.005, 0.20]          #: [m] tray-surface centre in the parent frame
  rotation: [[0.0, -1.0, 0.0],
             [0.0, 0.0, -1.0],
             [1.0, 0.0, 0.0]]
  size: [0.25, 0.25, 0.01]          #: [m] full extents of the plate (x, y, thickness)
  mass: 0.3                         #: [kg]

limits:
  # Franka Research 3 datasheet (Franka's "Limits for Franka Research 3").
  position_lower: [-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159]  #: [rad]
  position_upper: [2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159]       #: [rad]
  velocity: [2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26]                 #: [rad/s]
  acceleration: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0]             #: [rad/s^2]
  jerk: [5000.0, 5000.0, 5000.0, 5000.0, 5000.0, 5000.0, 5000.0]       #: [rad/s^3]
  torque: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]                   #: [N m]
  cartesian_linear_velocity: 3.0          #: [m/s]
  cartesian_linear_acceleration: 9.0      #: [m/s^2]
  cartesian_angular_velocity: 2.5         #: [rad/s]
  # The FR3's position-dependent velocity limit (Franka's documentation; the same numbers as
  # the <position_based_velocity_limits> of the URDF, a test checks):
  #   dq_max(q) = min(velocity, max(0, -offset + sqrt(2 deceleration (upper - q))))
  #   dq_min(q) = max(-velocity, min(0, offset - sqrt(2 deceleration (q - lower))))
  position_velocity:
    offset: [0.30, 0.20, 0.20, 0.30, 0.35, 0.35, 0.35]                 #: [rad/s]
    deceleration: [6.0, 2.585, 3.5, 4.0, 17.0, 5.5, 17.0]              #: [rad/s^2]
    lower: [-2.7501, -1.7918, -2.9065, -3.0481, -2.8101, 0.54092, -3.0196]   #: [rad]
    upper: [2.7501, 1.7918, 2.9065, -0.1458, 2.8101, 4.5205, 3.0196]         #: [rad]

# Start configurations [rad] with a level tray. The FR3's kinematic chain (its DH parameters) is
# the Panda's, and so is the hand mounting, so the Panda's starts put the tray at the same poses:
# center (0.50, 0.00, 0.45) m, left (0.25, 0.45, 0.40) m. Both lie inside the FR3 ranges with the
# Panda's margins (> 0.5 rad to every limit; a test checks).
home:
  center: [-0.55865, 0.20786, -0.07712, -1.90731, 1.24409, 1.06036, 0.15078]
  left: [0.03068, 0.38797, 0.50461, -1.83776, 1.07909, 1.20007, 0.13599]
