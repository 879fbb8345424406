# The joint_trajectory_controller (ROS 2 Jazzy, ros2_controllers) parameters this package relies on,
# for franka_ros2's FR3 arm controller. Load it AFTER franka_ros2's controllers file, as one more
# params file of the ros2_control_node (later files override earlier ones), e.g. in a copy of
# franka_bringup's launch: parameters=[controllers_yaml, <share>/cvmpc_ros/config/franka_jtc.yaml, ...].
# The PID gains and the controller type stay franka_ros2's; only what the rolling trajectories of
# cvmpc_ros/control/rolling.py need is set here. Several of these are read-only: they take effect
# when the controller is loaded, not through `ros2 param set`. With namespace:=NS the node names
# resolve below /NS, which the /** wildcard covers.
/**:
  fr3_arm_controller:
    ros__parameters:
      # every message names all seven joints, in the profile's order (config/robots/fr3.yaml)
      joints: [fr3_joint1, fr3_joint2, fr3_joint3, fr3_joint4, fr3_joint5, fr3_joint6, fr3_joint7]
      # franka_ros2 drives the FR3 by torque: the JTC's PID on the joint error (gains: franka_ros2's)
      command_interfaces: [effort]
      # position and velocity: the PID's error and its derivative; velocity also lets a path-tolerance
      # violation decelerate instead of jumping
      state_interfaces: [position, velocity]
      # our messages always name all joints; a partial one is a bug and must be rejected
      allow_partial_joints_goal: false
      # a message arriving before its first point is joined from the last *desired* state, not the
      # measured one: consecutive messages then agree exactly (MPC-style trajectories over many
      # messages), and a tracking error never becomes a jump. (Messages normally arrive after their
      # first point, where either setting samples the message itself.)
      interpolate_from_desired_state: true
      # every point carries positions, velocities and accelerations: quintic splines, no integration
      interpolation_method: splines
      allow_integration_in_goal_trajectories: false
      # false is fine: every message ends in its braking tail, at rest (velocity exactly 0)
      allow_nonzero_velocity_at_trajectory_end: false
      # 0: off. After the braking tail the JTC holds the last point (the planned stop) for ever; a
      # timeout would instead hold wherever the arm is then (no better), and it must exceed goal_time
      cmd_timeout: 0.0
      # the trajectory is on the robot clock (header.stamp): a speed scaling would stretch it and the
      # overlapping messages would disagree. Keep 1.
      speed_scaling:
        initial_scaling_factor: 1.0
      constraints:
        # at rest at the end of a trajectory: |dq| below this [rad/s]
        stopped_velocity_tolerance: 0.01
        # 0: no time limit on reaching the last point (our last points are planned stops, usually
        # replaced long before they are reached)
        goal_time: 0.0
        # per joint: 'trajectory' [rad] the path tolerance: beyond it the JTC holds position at once
        # (an abrupt stop, also for topic trajectories in Jazzy), so it is a last resort, twice the
        # controller's re-anchor tolerance (0.05 rad: beyond that the controller re-plans from the
        # measured state first). 'goal' 0: the end point is not checked (it is a planned stop).
        fr3_joint1: {trajectory: 0.1, goal: 0.0}
        fr3_joint2: {trajectory: 0.1, goal: 0.0}
        fr3_joint3: {trajectory: 0.1, goal: 0.0}
        fr3_joint4: {trajectory: 0.1, goal: 0.0}
        fr3_joint5: {trajectory: 0.1, goal: 0.0}
        fr3_joint6: {trajectory: 0.1, goal: 0.0}
        fr3_joint7: {trajectory: 0.1, goal: 0.0}
