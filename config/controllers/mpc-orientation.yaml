description: >-
  No friction model: a high tray-orientation cost keeps the tray level (paper baseline MPC_orientation).
base: _base
orientation: {weight: 5000.0}   # on (1 - cos tilt)
