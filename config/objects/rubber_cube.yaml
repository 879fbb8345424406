# The paper's cube with a rubber base: mu 0.6 (not 0.3), so it slides only at twice the
# acceleration of the plain cube; half width / CoM height = 1, it never tips first.
name: rubber_cube
shape: box
size: [0.05, 0.05, 0.05]   # [m] full extents
mass: 0.05                 # [kg]
mu: 0.6
