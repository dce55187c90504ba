# Tiny TD-MPC on the MJX point mass (tests and CPU smoke runs): ground-truth reward, ~1 min on 2 CPU cores.
tasks: [pointmass]
seeds: [0]
tdmpc:
  iterations: 4
  num_samples: 64
  num_elites: 8
  horizon: 3
  batch_size: 64
  lr: 3.0e-3
  schedule_steps: 1000
  horizon_init: 3
  seed_steps: 400
  enc_dim: 32
  mlp_dim: 64
  latent_dim: 16
reward:
  frames: {height: 16, width: 16}
n_envs: 4
episode_length: 50
action_repeat: 1
train_steps: 2400
eval_every: 1200
eval_episodes: 16
gif_size: 32
out_dir: runs/tdmpc_tiny
ckpt_every: 2
