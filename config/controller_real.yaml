# Parameters of the controller node on the real arm (franka_ros2, launch/real.launch.py):
#   ros2 launch cvmpc_ros real.launch.py                      # FR3, mpc-friction, cube
# The same keys as config/controller.yaml (the simulation's file); the differences are the
# hardware-safe defaults: the controller starts disabled (call ~/enable with true once the arm, the
# tray and the object are ready), any halt (stale joint states, a limit, the motion bounds) disables
# it again (~/enable true, then a new goal), it uses half the acceleration and jerk limits, and the
# table plane is set. Everything is timed by the robot's clock (franka/joint_states' stamps).
# The robot profile (robot: fr3) and the remaps come from the launch file.
controller:
  ros__parameters:
    controller: mpc-friction        # a name of config/controllers/ or a YAML path
    model: ""                       # value-ensemble model for CV-MPC; empty = the shipped default
    object: cube                    # the object the friction model believes: name or YAML path
    mu: 0.0                         # believed friction coefficient; <= 0: the object's own
    rate: 50.0                      # [Hz] control rate; must match the controller's period
    sync: false                     # real time: a steady-clock timer (never lockstep on hardware)
    step_budget: 0.016              # [s] an MPPI iteration after a step's first only if it fits in this
                                    #   (a busy robot PC costs the plan an iteration, not the 50 Hz)
    stale_timeout: 0.05             # [s] franka/joint_states comes at 1 kHz: 50 ms without one is stale
    receive_timeout: 1.0            # [s] sync mode only
    stamp: robot                    # header.stamp on the robot clock: a late message changes nothing
    world_frame: world              # goals on /goal_pose must be in this frame (the robot base)
    device: cpu                     # torch device of the MPC
    torch_threads: 1                # torch intra-op threads
    # Hardware safety
    start_enabled: false            # disabled until ~/enable true
    halt_disables: true             # a halt disables: ~/enable true, then a new goal, resume
    limit_fraction: 0.5             # [-] half the controller file's acceleration and jerk fractions
    motion_bounds: true             # every sent knot inside the box and above the table
    table_height: 0.0               # [m] world z of the table top: MEASURE IT for your set-up (0: the
                                    #   plane the base stands on)
    table_clearance: 0.05           # [m] every collision sphere at least this above the table
    box_margin: 0.02                # [m] how far the tray origin may pass the workspace box
    bounds_cost_weight: 100000.0    # [1/m^2] the bounds priced on the MPC rollouts (tray only; 0: off), as
                                    #   in the evaluated controller; the check and the braking tail keep them
    collision: ""                   # collision-sphere file; empty = the shipped config/collision.yaml
