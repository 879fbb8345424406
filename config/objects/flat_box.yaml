# A flat box (a phone-sized case): wide footprint, low CoM (0.015 m), cannot tip before it slides.
name: flat_box
shape: box
size: [0.10, 0.08, 0.03]   # [m] full extents
mass: 0.15                 # [kg]
mu: 0.3
