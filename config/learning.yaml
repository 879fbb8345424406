# Offline learning: labelling and training of the value ensemble (paper Sec. III-A, Eq. 1).
# Read by cvmpc_ros.learning.training.load_train_config (section 'train'); every field is
# documented with its unit on TrainConfig. 'cvmpc train' flags override these.
train:
  obs_set: rot            #: full | vel_acc_rot | vel_acc | rot (observations.py)
  ensemble_size: 80       #: K (paper default)
  hidden: [32, 32]        #: hidden layer sizes; K=80 x [32, 32] on 9 features evaluates
                          #: 5,120 states in ~14 ms on this 2-core CPU (chunks of 512)
  activation: relu        #: relu | silu | tanh
  layer_norm: false       #: LayerNorm per hidden layer (paper code); ~3x slower inference on CPU
  target: value           #: value (Bellman, Eq. 1) | cost (one-step cost, mpc-learned-cost)
  gamma: 0.99             #: [-] discount per control step (0.02 s)
  # 150 epochs x ceil(10,000 / 256) = 5,850 Adam steps: ~2.3 min for K=80 on 10k transitions
  # (1 torch thread, this CPU, under load), and the 200-step chain test converges.
  epochs: 150
  batch_size: 256         #: per member per step
  lr: 0.0003              #: Adam (paper code)
  weight_decay: 0.0
  target_tau: 1.0         #: >= 1: bootstrap from the same network under no_grad (paper code); < 1: Polyak
  normaliser: standard    #: standard (mean/std) | minmax
  min_input_scale: 0.01   #: floor of the per-feature input scale (feature units)
  seed: 0
  device: cpu
