# The paper's real-world training cube (case study 1): 0.06 kg, CoM 0.025 m above the
# contact surface, PLA with a smooth finish (mu 0.3). Side 0.05 m, so the CoM is central.
name: cube_real
shape: box
size: [0.05, 0.05, 0.05]
mass: 0.06
mu: 0.3
com_offset: [0.0, 0.0, 0.0]   # CoM at 0.025 m height = the geometric centre
