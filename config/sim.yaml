# The MuJoCo simulator of the waiter scene: contact physics, the emulated Franka joint
# controller and the lockstep simulator. Read by sim_bridge (scene.py, joint_controller.py,
# simulator.py); every field is documented with its unit in those modules' dataclasses.
physics:
  timestep: 0.001            #: [s] 1 kHz, the rate of the Franka's own joint controller
  # Elliptic friction cones with a high impratio: pyramidal cones creep under static friction
  # (3.2 mm in 2 s at tan(theta) = 0.8 mu), elliptic + impratio 10 creeps ~0.2 mm.
  cone: elliptic
  impratio: 10.0             #: [-] frictional-to-normal constraint impedance ratio
  iterations: 100            #: [-] main solver iterations (Newton)
  tolerance: 1.0e-10         #: [-] main solver tolerance
  # Noslip post-processing removes the residual soft-constraint creep of static friction
  # (it acts on the friction dimensions only; sliding still happens at the Coulomb limit).
  noslip_iterations: 10      #: [-]
  noslip_tolerance: 1.0e-8   #: [-]
  # Tray-object contact (an explicit geom pair; no other contacts exist in the scene).
  condim: 3                  #: [-] 3 = normal + 2D sliding friction
  solref: [0.005, 1.0]       #: [s, -] contact time constant and damping ratio
  solimp: [0.95, 0.99, 0.001, 0.5, 2.0]  #: [-, -, m, -, -] impedance (dmin, dmax, width, mid, power)
  margin: 0.0                #: [m] contact margin

joint_controller:
  # Inverse dynamics (MuJoCo's own mass matrix and bias forces) plus a PD loop written in
  # acceleration units: tau = M (ddq_des + kp (q_des - q) + kd (dq_des - dq)) + bias, clipped
  # to the torque limits of the robot profile (config/robots/). Gains per joint j1..j7.
  kp: [10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0, 10000.0]  #: [1/s^2] (omega_n = 100 rad/s)
  kd: [200.0, 200.0, 200.0, 200.0, 200.0, 200.0, 200.0]               #: [1/s] (critically damped)

tracking:
  # The simulated robot's joint controller (sim_bridge/tracking.py), at every physics step:
  #   computed_torque: the joint_controller section above (an ideal, very stiff robot);
  #   franka_pid: franka_ros2's fr3_arm_controller, a joint_trajectory_controller with the effort
  #     interface: tau = p e + i integral(e) + d de per joint (control_toolbox PID, |i term| <=
  #     i_clamp), plus libfranka's gravity compensation of the arm and the tray (the object is
  #     not compensated: a disturbance, as on the real arm), clipped to the torque limits.
  mode: computed_torque      #: computed_torque | franka_pid
  franka_pid:                # franka_bringup's defaults, j1..j7
    p: [600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0]  #: [N m/rad]
    d: [30.0, 30.0, 30.0, 30.0, 10.0, 10.0, 5.0]          #: [N m s/rad]
    i: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]                #: [N m/(rad s)]
    i_clamp: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]          #: [N m]
    gravity_compensation: true #: the robot adds the gravity torque of the arm and the tray

simulator:
  control_period: 0.02       #: [s] the clients' command period (50 Hz), a multiple of physics.timestep
  tip_angle_deg: 30.0        #: [deg] object tilt relative to the tray that counts as tipped
  fall_depth: 0.02           #: [m] object origin this far below the tray surface counts as fallen
