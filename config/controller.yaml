# Parameters of the controller node (ROS 2 params-file format):
#   ros2 run cvmpc_ros controller --ros-args --params-file config/controller.yaml
# Everything is timed by the robot's clock (the /joint_states stamps): beside sim_bridge no
# use_sim_time is needed (it only aligns this node's log times with the simulation). The MPC, cost,
# safety, rolling-trajectory and braking settings come from config/controllers/<controller>.yaml,
# the robot from config/robots/<robot>.yaml (node parameter robot, default panda) and the goal
# workspace box from config/workspace.yaml.
controller:
  ros__parameters:
    controller: mpc-friction        # a name of config/controllers/ (mpc-friction | mpc-biased |
                                    #   mpc-orientation | mpc-goal | cvmpc | ...) or a YAML path
    model: ""                       # value-ensemble model for CV-MPC; empty = the shipped default
                                    #   (stored but ignored by the mpc-* controllers)
    object: cube                    # the object the friction model believes: name or YAML path
    mu: 0.0                         # believed friction coefficient; <= 0: the object's own
    rate: 50.0                      # [Hz] control rate; must match the controller's period (the
                                    #   trajectory's points lie on that 20 ms grid)
    sync: false                     # true: one message per joint state with a new stamp, no timer
                                    #   (lockstep with sim_bridge sync:=true; exact experiments)
    step_budget: 0.016              # [s] real time: an MPPI iteration after a step's first runs only if
                                    #   it is predicted to end within this of the step's start (a slow CPU
                                    #   minute costs the plan an iteration, not the rate); 0: every
                                    #   iteration. sync (and cvmpc eval) always run every iteration
    stale_timeout: 0.05             # [s] real time: no joint state of a new stamp for this long is
                                    #   stale: stop after the committed knots, status halted-stale-state
    receive_timeout: 1.0            # [s] sync: no answer to a command for this long is stale (the
                                    #   simulation clock stops with a dead bridge)
    stamp: robot                    # robot: header.stamp on the robot clock, so a message arriving up to
                                    #   ~50 ms after its tick changes nothing | zero: "start on
                                    #   arrival" (points re-timed from the send time; latency shifts them)
    world_frame: world              # goals on /goal_pose must be in this frame
    device: cpu                     # torch device of the MPC
    torch_threads: 1                # torch intra-op threads (small tensors: 1 is fastest)
    # Hardware safety (the simulation's values; config/controller_real.yaml has the real arm's)
    start_enabled: true             # false: goals are rejected until ~/enable true
    halt_disables: false            # true: a halt (stale state, a limit) also disables: ~/enable true,
                                    #   then a new goal, resume
    limit_fraction: 1.0             # [-] (0, 1]: times the controller file's acceleration and jerk
                                    #   fractions (safety filter, rollouts, braking tail)
    motion_bounds: true             # every sent knot, braking tail included: the tray origin inside the
                                    #   workspace box (config/workspace.yaml) + box_margin, every collision
                                    #   sphere (config/collision.yaml) table_clearance above the table
    table_height: 0.0               # [m] world z of the table top (0: the plane the base stands on)
    table_clearance: 0.02           # [m]
    box_margin: 0.03                # [m] how far the tray origin may pass the workspace box
    bounds_cost_weight: 100000.0    # [1/m^2] the same bounds priced on the MPC rollouts (tray origin, its
                                    #   stopping point, the tray's spheres; 0: off). `cvmpc eval` and the
                                    #   real-time bench's lockstep reference read it from here too, so they
                                    #   run this controller; without it the plan could leave the box by more
                                    #   than box_margin in real time and the check halted (docs/command-path.md)
    collision: ""                   # collision-sphere file; empty = the shipped config/collision.yaml
