# A short cylinder (a hockey-puck-like disc): radius 0.04 m, height 0.02 m, very stable.
name: puck
shape: cylinder
radius: 0.04               # [m]
height: 0.02               # [m]
mass: 0.08                 # [kg]
mu: 0.3
