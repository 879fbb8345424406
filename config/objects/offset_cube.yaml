# The paper's cube with an off-centre weight: CoM 0.012 m towards +x of the geometric centre
# (tips more easily towards +x, and its contact forces are unequal).
name: offset_cube
shape: box
size: [0.05, 0.05, 0.05]   # [m] full extents
mass: 0.1                  # [kg]
mu: 0.3
com_offset: [0.012, 0.0, 0.0]  # [m] CoM - geometric centre
