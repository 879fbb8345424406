# Parameters of the recorder node (ROS 2 params-file format):
#   ros2 run cvmpc_ros recorder --ros-args --params-file config/recorder.yaml
# One bag per episode, opened by ~/start_episode and closed by ~/stop_episode:
#   <output_dir>/<prefix>_<YYYYmmdd-HHMMSS>_<NNNN>.mcap
# (local wall-clock time of the episode start; NNNN the episode counter of this recorder run,
# from 0000; bags are never overwritten). ~/mark_slip writes a 'slip' event (std_msgs/Header on
# /recorder/events, stamped with the node clock) into the open bag. Log time of every message =
# its receive time on the node clock (run with use_sim_time:=true beside sim_bridge).
recorder:
  ros__parameters:
    output_dir: bags                # directory of the bags (relative: to the working directory)
    prefix: episode                 # file name prefix
    flush_period: 0.5               # [s] wall time between chunk flushes + fsync: a crash
                                    #   (kill -9) loses at most about this much
    auto_start: false               # open the first episode at startup
    reliability: reliable           # reliable | best_effort (also matches best-effort publishers)
    source: sim                     # sim | operator (the real robot: the /sim/* below are not recorded)
    topics:                         # what to record: episode-bag topics (types from
      - /joint_states               #   cvmpc_ros/bags/format.py) or 'NAME:pkg/msg/Type'
      - /joint_command
      - /goal_pose
      - /tray/pose
      - /tray/twist
      - /tray/accel
      - /sim/tray_pose
      - /sim/object_pose
      - /sim/slip
    metadata:                       # the bag's cvmpc_episode metadata, read at each episode start
      object: ""                    #   (empty: left out; a sequencing node such as the
      seed: ""                      #   demonstrator sets them through the parameter services)
      start: ""
      goal: ""
      source: ""                    #   empty: 'recorder'
      controller: ""                #   the controller that drove the robot, e.g. mpc-friction
