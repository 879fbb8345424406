"""The Panda side of the MPC: rollout, cost terms, safety filter and named controllers.

Everything here is torch + Pinocchio only (no MuJoCo, no rclpy), so it runs against the real
robot as well as the simulator.
"""
