# A tall, slender box: half width / CoM height = 0.02 / 0.08 = 0.25 < mu = 0.3, so a lateral
# acceleration tips it (at 0.25 g) before it can slide (at 0.3 g).
name: thin_tall_box
shape: box
size: [0.04, 0.04, 0.16]   # [m] full extents
mass: 0.1                  # [kg]
mu: 0.3
