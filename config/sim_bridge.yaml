# Parameters of the sim_bridge node (ROS 2 params-file format):
#   ros2 run cvmpc_ros sim_bridge --ros-args --params-file config/sim_bridge.yaml
# Physics, control period (0.02 s) and the joint controller come from config/sim.yaml;
# the robot (joint names, limits, start configurations) from config/panda.yaml.
sim_bridge:
  ros__parameters:
    object: cube                    # object on the tray: a name of config/objects/ or a YAML path
    start: center                   # start configuration of config/panda.yaml: center | left
    sync: false                     # true: lockstep, each joint_command advances one control period
                                    #   and then the state is published; false: real time
    joint_state_rate: 500.0         # [Hz] real time: /joint_states and /clock rate (1..1000);
                                    #   sync mode publishes one state per command
    command_timeout: 0.1            # [s] real-time mode: when the newest joint_command is older than
                                    #   this (header stamp vs the simulation clock), brake to rest
    brake_acceleration_scale: 0.5   # fraction of the joint acceleration limits used when braking
    interpolation: ruckig           # sync mode: ruckig (jerk-limited) | hold (the in-process
                                    #   evaluation's held acceleration, bit-exact); real time: ruckig
    clock_rate: 100.0               # [Hz] real time: /clock rate (each use_sim_time subscriber
                                    #   handles every /clock message)
    command_convention: semi_implicit  # semi_implicit (this package's controllers: dq_k is the
                                    #   period's average velocity) | exact (the state at its time)
    marker_rate: 10.0               # [Hz] /sim/markers (tray, object, goal) for RViz
