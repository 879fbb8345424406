# The hasty demonstrator of scripts/make-default-model.sh: mpc-friction with a goal approach twice
# as hard (3 m/s^2, 1 m/s); with the collection's over-confident mu (--mu 0.6 .. --mu-max 1.0) it
# slips on some of its moves, so that the learner sees slips, which the shipped demonstrator
# (1.5 m/s^2) almost never has. Not a controller of its own (a leading '_': not listed).
base: mpc-friction
goal: {approach_acceleration: 3.0, approach_speed: 1.0}
