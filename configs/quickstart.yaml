# a2a quickstart: the visual-planning pipeline end to end on a tiny built-in default (CPU, ~10 min):
# demos of two tasks -> tiny AnimateDiff from config (random weights) -> tiny in-domain model +
# inverse dynamics -> closed-loop planning with inverse probabilistic adaptation -> table + GIFs.
tasks: [drawer-open, drawer-close]
expert_episodes: 4        # per task, plus as many suboptimal (30% expert) episodes
demo_steps: 100         # drawer-open experts succeed after ~90 steps
render:
  height: 64
  width: 64
  camera: corner2
  camera_pos: [0.75, 0.075, 0.7]
  fast: true
  flip_vertical: true
indomain_steps: 300
indomain_clips: 64
idm_epochs: 10
plan_steps: 40
ddim_steps: 10            # paper: 25
seeds: [0]
rollouts: 2
out_dir: outputs/quickstart
