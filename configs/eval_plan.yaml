# a2a eval-plan: visual planning success (paper Table "Visual Planning on MetaWorld"): 9 tasks x
# 5 seeds x 3 rollouts per method, 25 DDIM steps, closed loop (first action of every plan).
# Methods name their checkpoints; a missing one stops the run before any env work.
methods:
  - {name: in-domain-only, mode: indomain, indomain: runs/indomain}
  - {name: vanilla-animatediff, mode: vanilla, large: checkpoints/animatediff}
  - {name: prob-adaptation, mode: pa, indomain: runs/indomain, large: checkpoints/animatediff}
  - {name: inverse-prob-adaptation, mode: ipa, indomain: runs/indomain, large: checkpoints/animatediff}
tasks: [door-close, door-open, window-close, window-open, drawer-close, drawer-open, coffee-push, soccer, button-press]
seeds: [0, 1, 2, 3, 4]
rollouts: 3
max_steps: 200
idm: runs/idm
codec: animatediff          # the large model's SD VAE; "standin" = weight-free JAX stand-in (tests)
sampler:
  num_steps: 25
  eta: 0.0
  guidance: null            # w comes from each method's composition (paper defaults)
  spacing: linspace
  steps_offset: 1
  set_alpha_to_one: false
oracle_horizon: 1
render:
  height: 512
  width: 512
  camera: corner2
  camera_pos: [0.75, 0.075, 0.7]
  fast: false
  flip_vertical: true
sample_seed: 0
gif_envs: 1
out_dir: outputs/eval_plan
merge: []
devices: 1                  # envs split over this many devices (0: all), one torch AnimateDiff replica per device
