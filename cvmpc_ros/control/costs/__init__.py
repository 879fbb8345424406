"""Cost terms of the Panda MPC, one idea per module; each returns weighted (N, H) costs."""
