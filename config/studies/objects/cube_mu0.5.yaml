# The paper's simulation cube (config/objects/cube.yaml) with a true mu of 0.5: the biased-demonstrator
# study (paper Fig. 6), whose demonstrator believes mu 0.6.
name: cube_mu0.5
shape: box
size: [0.05, 0.05, 0.05]   # [m] full extents
mass: 0.05                 # [kg]
mu: 0.5
