# Parameters of the sim_bridge node (ROS 2 params-file format):
#   ros2 run cvmpc_ros sim_bridge --ros-args --params-file config/sim_bridge.yaml
# Physics, control period (0.02 s) and the joint controller's gains come from config/sim.yaml;
# the robot (joint names, limits, start configurations, model) from config/robots/<robot>.yaml.
# joint_command is executed as a ROS 2 Jazzy joint_trajectory_controller (JTC) at 1 kHz does
# (sim_bridge/jtc.py); the three JTC parameters below have franka_ros2's values.
sim_bridge:
  ros__parameters:
    robot: panda                    # robot profile: panda | fr3 (config/robots/) or a YAML path
    arm_prefix: ""                  # joint name prefix; "": the profile's (panda_, fr3_)
    object: cube                    # object on the tray: a name of config/objects/ or a YAML path
    start: center                   # start configuration of the robot profile: center | left
    sync: false                     # true: lockstep, each valid joint_command advances one control
                                    #   period and then the state is published; false: real time
    tracking: computed_torque       # the simulated robot's joint controller: computed_torque (ideal)
                                    #   | franka_pid (franka_ros2's effort PID + gravity compensation)
    interpolate_from_desired_state: true   # JTC: splice a new trajectory onto the desired state
                                    #   (false: onto the measured state)
    allow_nonzero_velocity_at_trajectory_end: false  # JTC: reject a message whose last point moves
    cmd_timeout: 0.0                # [s] JTC: hold the measured position this long after the last
                                    #   point (0 = off, JTC's default; the last point is held)
    joint_state_rate: 500.0         # [Hz] real time: /joint_states rate (1..1000);
                                    #   sync mode publishes one state per command
    clock_rate: 100.0               # [Hz] real time: /clock rate (each use_sim_time subscriber
                                    #   handles every /clock message)
    marker_rate: 10.0               # [Hz] /sim/markers (tray, object, goal) for RViz
