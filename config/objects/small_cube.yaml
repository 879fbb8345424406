# A small, light cube: 0.04 m side, 0.03 kg (the lightest object), mu 0.3 (case study 1).
name: small_cube
shape: box
size: [0.04, 0.04, 0.04]   # [m] full extents
mass: 0.03                 # [kg]
mu: 0.3
