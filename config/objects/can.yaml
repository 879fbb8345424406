# A full soda can (simplified to a uniform cylinder): radius 0.033 m, height 0.12 m, 0.3 kg;
# radius / CoM height = 0.55 > mu, so it slides before it tips.
name: can
shape: cylinder
radius: 0.033              # [m]
height: 0.12               # [m]
mass: 0.3                  # [kg]
mu: 0.3
