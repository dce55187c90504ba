# a2a quickstart config=miniature_gpu: the miniature benchmark at the GPU size (a2a_jax/eval/miniature.py):
# all 14 tasks of the paper's table (7 seen, 7 unseen), the paper's 25 expert + 25 suboptimal demos
# per task, 5 seeds x 3 rollouts, 25 DDIM steps, 200-step rollouts. Same stand-in prior as the CPU size.
seen_tasks: [assembly, dial-turn, reach, peg-unplug-side, lever-pull, coffee-push, door-close]
unseen_tasks: [door-open, window-close, window-open, drawer-close, drawer-open, soccer, button-press]
demos:
  expert_episodes: 25
  suboptimal_episodes: 25
  max_steps: 200
  batch_size: 25
indomain_steps: 20000
indomain_clips: 4000
idm_epochs: 20
finetune_steps: 2000
planning:
  seeds: [0, 1, 2, 3, 4]
  rollouts: 3
  max_steps: 200
  actions_per_plan: 1
  ddim_steps: 25
scores:
  seeds: [0, 1, 2, 3, 4]
  episodes: 5
  clips: 16
out_dir: outputs/miniature_gpu
