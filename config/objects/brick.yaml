# A heavy toy brick: elongated footprint (0.12 x 0.06 m), the heaviest object (0.3 kg).
name: brick
shape: box
size: [0.12, 0.06, 0.05]   # [m] full extents
mass: 0.3                  # [kg]
mu: 0.3
