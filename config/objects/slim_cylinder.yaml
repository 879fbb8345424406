# A slim, tall cylinder (a marker pen stood on end, scaled up): radius / CoM height =
# 0.02 / 0.075 = 0.27 < mu = 0.3, so a lateral acceleration tips it before it slides.
name: slim_cylinder
shape: cylinder
radius: 0.02               # [m]
height: 0.15               # [m]
mass: 0.1                  # [kg]
mu: 0.3
