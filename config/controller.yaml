# Parameters of the controller node (ROS 2 params-file format):
#   ros2 run cvmpc_ros controller --ros-args --params-file config/controller.yaml
# With sim_bridge add `-p use_sim_time:=true` (its /clock stamps the joint states; the
# launch file launch/sim.launch.py does). The controller's MPC, cost and safety settings come
# from config/controllers/<controller>.yaml, the robot from config/panda.yaml and the goal
# workspace box from config/workspace.yaml.
controller:
  ros__parameters:
    controller: mpc-friction        # a name of config/controllers/ (mpc-friction | mpc-biased |
                                    #   mpc-orientation | mpc-goal) or a YAML path
    model: ""                       # value-ensemble model for CV-MPC; empty = the shipped default
                                    #   (stored but ignored by the mpc-* controllers)
    object: cube                    # the object the friction model believes: name or YAML path
    mu: 0.0                         # believed friction coefficient; <= 0: the object's own
    rate: 50.0                      # [Hz] control rate (timer, real-time mode); commands carry
                                    #   time_from_start = 1/rate
    sync: false                     # true: one step per joint state with a new stamp, no timer
                                    #   (lockstep with sim_bridge sync:=true; exact experiments)
    stale_timeout: 0.05             # [s] joint states older than this (stamp vs node clock) are
                                    #   stale: brake to rest, status halted-stale-state
    receive_timeout: 0.25           # [s] steady (wall) time without a joint state (sync: without an
                                    #   answer to a command) that also counts as stale -- the
                                    #   simulation clock stops with a dead bridge
    brake_acceleration_scale: 0.25  # fraction of the joint acceleration limits for the stop of a halt
                                    #   (stale states, limit, disable); all joints together
    world_frame: world              # goals on /goal_pose must be in this frame
    device: cpu                     # torch device of the MPC
    torch_threads: 1                # torch intra-op threads (small tensors: 1 is fastest)
    output_lead: 0.003              # [s] real time: each period's command goes out (output thread) this
                                    #   long before the planner's tick: no MPC step runs at a send
