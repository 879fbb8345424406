# The hasty demonstrator of scripts/make-default-model.sh: mpc-friction with a harder goal approach
# (3 m/s^2, against the shipped 2.5 m/s^2; session 12 raised the shipped one from 1.5); with the
# collection's over-confident mu (--mu 0.6 .. --mu-max 1.0) it slips on more of its moves, so that
# the learner sees slips the shipped demonstrator rarely has. Not a controller of its own (a leading
# '_': not listed).
base: mpc-friction
goal: {approach_acceleration: 3.0, approach_speed: 1.0}
