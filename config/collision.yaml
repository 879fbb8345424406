# Collision spheres of the arm, the hand and the tray (cvmpc_ros/robot/collision_spheres.py): each
# fixed to a frame of the robot model, centre [m] in that frame, radius [m]. Frames: joint1..joint7
# (the frame of the i-th actuated joint = link i of the Franka URDFs), hand (the tray's parent frame),
# tray (origin at the centre of the tray's top surface, z its normal). A conservative cover of the
# Panda / FR3 links (the two arms share their kinematic layout); the controller keeps every sphere
# above the table plane and the tray origin inside the workspace box (cvmpc_ros/control/motion_bounds.py).
spheres:
  # link 1: the column above the base (turns about the vertical axis only)
  - {frame: joint1, center: [0.0, 0.0, -0.06], radius: 0.08}
  # link 2 / upper arm: the shoulder to the elbow (joint 3's origin is 0.316 m along -y)
  - {frame: joint2, center: [0.0, 0.0, 0.0], radius: 0.08}
  - {frame: joint2, center: [0.0, -0.105, 0.0], radius: 0.07}
  - {frame: joint2, center: [0.0, -0.21, 0.0], radius: 0.07}
  # link 3: the elbow (joint 4's origin is 0.0825 m along x)
  - {frame: joint3, center: [0.0, 0.0, 0.0], radius: 0.075}
  - {frame: joint3, center: [0.0825, 0.0, 0.0], radius: 0.075}
  # link 4 / forearm: the elbow to the wrist (joint 5's origin at [-0.0825, 0.384, 0])
  - {frame: joint4, center: [-0.0206, 0.096, 0.0], radius: 0.065}
  - {frame: joint4, center: [-0.0413, 0.192, 0.0], radius: 0.065}
  - {frame: joint4, center: [-0.0619, 0.288, 0.0], radius: 0.065}
  # links 5-7: the wrist and the flange (joint 7's origin is 0.088 m along x of joint 6)
  - {frame: joint5, center: [0.0, 0.0, 0.0], radius: 0.065}
  - {frame: joint6, center: [0.0, 0.0, 0.0], radius: 0.065}
  - {frame: joint6, center: [0.088, 0.0, 0.0], radius: 0.06}
  - {frame: joint7, center: [0.0, 0.0, 0.07], radius: 0.055}
  # the hand: its body is about 0.2 m wide along its y axis
  - {frame: hand, center: [0.0, -0.06, 0.04], radius: 0.045}
  - {frame: hand, center: [0.0, 0.0, 0.04], radius: 0.045}
  - {frame: hand, center: [0.0, 0.06, 0.04], radius: 0.045}
  # the tray plate (0.25 x 0.25 x 0.01 m below its top surface): a plate's lowest point is always one
  # of its bottom corners, so spheres on the corners (radius: the thickness) bound it from below
  # exactly; the centre and the edge midpoints bound it where it is level
  - {frame: tray, center: [0.0, 0.0, -0.005], radius: 0.01}
  - {frame: tray, center: [0.125, 0.0, -0.005], radius: 0.01}
  - {frame: tray, center: [-0.125, 0.0, -0.005], radius: 0.01}
  - {frame: tray, center: [0.0, 0.125, -0.005], radius: 0.01}
  - {frame: tray, center: [0.0, -0.125, -0.005], radius: 0.01}
  - {frame: tray, center: [0.125, 0.125, -0.005], radius: 0.01}
  - {frame: tray, center: [0.125, -0.125, -0.005], radius: 0.01}
  - {frame: tray, center: [-0.125, 0.125, -0.005], radius: 0.01}
  - {frame: tray, center: [-0.125, -0.125, -0.005], radius: 0.01}
