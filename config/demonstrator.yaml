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
# source: operator is the real robot (no simulator, no /sim/*): per episode the arm is homed
# through the controller (home_position as a goal), the operator confirms the object is placed
# (~/object_placed), reaching is judged by forward kinematics of /joint_states (robot profile),
# and a slip comes only from the operator's ~/mark_slip ('cvmpc mark-slip'), forwarded to
# /recorder/mark_slip; run the recorder with source: operator too.
demonstrator:
  ros__parameters:
    source: sim                     # sim | operator (the real robot)
    robot: panda                    # robot profile (panda | fr3 | a YAML path): FK and home (operator)
    episodes: 10                    # episodes, then the node exits
    seed: 0                         # goals = those of 'cvmpc eval --seed' / 'cvmpc collect --seed'
    start: center                   # center | left (as the sim_bridge's)
    object: cube                    # for the bag metadata (as the sim_bridge's and controller's)
    controller: mpc-friction        # the controller node's controller, for the bag metadata
    time_limit: 8.0                 # [s] robot time per episode (state stamps since the goal)
    goal_tolerance: 0.02            # [m] tray-goal distance that counts as reached
    rest_tolerance: 0.02            # [-] ||[v; w]|| (m/s, rad/s) that counts as at rest
    settle_steps: 5                 # consecutive poses at the goal and at rest
    slip_limit: 0.02                # [m] sim: object displacement on the tray that ends an episode
    mark_slip: true                 # sim: then call /recorder/mark_slip (an operator-style label)
    wall_time_limit: 0.0            # [s] wall time per episode before 'stalled'; <= 0: 10 x time_limit + 30
    service_timeout: 30.0           # [s] wait for sim_bridge and recorder services at startup
    reset_service: /sim_bridge/reset
    recorder: /recorder             # the recorder node (its start/stop/mark_slip services)
    controller_enable: /controller/enable   # std_srvs/SetBool; '' = do not use
    # source: operator only
    # home_position: [0.5, 0.0, 0.45] # [m] home tray position; unset = the tray of the start configuration
    home_time_limit: 20.0           # [s] robot time to reach home (else the node stops with an error)
    place_timeout: 0.0              # [s] wall time to wait for ~/object_placed; <= 0: for ever
    slip_grace: 1.0                 # [s] a mark still counts this long after reached / timeout
    judge_period: 0.02              # [s] stamp time between judged joint states (1 kHz -> 50 Hz)
