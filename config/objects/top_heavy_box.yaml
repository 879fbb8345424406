# A box with a weight in its upper part: CoM 0.03 m above the geometric centre, i.e. 0.09 m
# above the tray; half width / CoM height = 0.025 / 0.09 = 0.28 < mu, so it tips before sliding.
name: top_heavy_box
shape: box
size: [0.05, 0.05, 0.12]   # [m] full extents
mass: 0.2                  # [kg]
mu: 0.3
com_offset: [0.0, 0.0, 0.03]   # [m] CoM - geometric centre
