# The paper's simulation cube (Sec. V-A): 0.05 m side, 0.05 kg, mu 0.3.
name: cube
shape: box
size: [0.05, 0.05, 0.05]   # [m] full extents
mass: 0.05                 # [kg]
mu: 0.3
