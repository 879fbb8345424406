# A drinking glass (uniform cylinder): radius 0.035 m, height 0.10 m, 0.15 kg.
name: glass
shape: cylinder
radius: 0.035              # [m]
height: 0.10               # [m]
mass: 0.15                 # [kg]
mu: 0.3
