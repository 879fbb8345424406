# Parameters of the demonstrator node (ROS 2 params-file format):
#   ros2 run cvmpc_ros demonstrator --ros-args --params-file config/demonstrator.yaml
# The demonstrator = a 'controller' node with controller:=mpc-friction (which drives the robot
# to /goal_pose) + this sequencing node (which never runs the MPC itself). Per episode it
# disables the controller (/controller/enable, if present), sets the recorder's metadata.*,
# calls /sim_bridge/reset and /recorder/start_episode, enables the controller, publishes a goal
# on /goal_pose (frame 'world'), waits for: tray (/sim/tray_pose) within goal_tolerance of the
# goal at rest -> reached; slip (/sim/slip) > slip_limit -> slip (+ /recorder/mark_slip);
# time_limit of simulation time -> timeout; the controller's /diagnostics says halted-* ->
# halted (rejected-goal -> rejected); then calls /recorder/stop_episode and logs a line.
# Run sim_bridge, controller and recorder with the same object/start (and sync) first.
demonstrator:
  ros__parameters:
    episodes: 10                    # episodes, then the node exits
    seed: 0                         # goals = those of 'cvmpc eval --seed' / 'cvmpc collect --seed'
    start: center                   # center | left (as the sim_bridge's)
    object: cube                    # for the bag metadata (as the sim_bridge's and controller's)
    controller: mpc-friction        # the controller node's controller, for the bag metadata
    time_limit: 8.0                 # [s] simulation time per episode (pose stamps since the goal)
    goal_tolerance: 0.02            # [m] tray-goal distance that counts as reached
    rest_tolerance: 0.02            # [-] ||[v; w]|| (m/s, rad/s) that counts as at rest
    settle_steps: 5                 # consecutive poses at the goal and at rest
    slip_limit: 0.02                # [m] object displacement on the tray that ends an episode
    mark_slip: true                 # then call /recorder/mark_slip (an operator-style label)
    wall_time_limit: 0.0            # [s] wall time per episode before 'stalled'; <= 0: 10 x time_limit + 30
    service_timeout: 30.0           # [s] wait for sim_bridge and recorder services at startup
    reset_service: /sim_bridge/reset
    recorder: /recorder             # the recorder node (its start/stop/mark_slip services)
    controller_enable: /controller/enable   # std_srvs/SetBool; '' = do not use
