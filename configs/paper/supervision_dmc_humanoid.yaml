# Paper Table "Policy Supervision on DMC" (humanoid walking): one run per reward mode, e.g.
#   a2a supervise config=paper/supervision_dmc_humanoid reward.composition.mode=ipa reward.indomain_dir=runs/indomain_humanoid
tasks: [dmc-humanoid-walk]
seeds: [1, 2, 3, 4, 5]
tdmpc: {iterations: 12, latent_dim: 100}
reward:
  source: tadpole
  composition: {mode: ipa}
  tadpole: {noise_level: null, sparse_scale: 0.0, windows_per_call: 4}
  frames: {height: 480, width: 480, camera: ''}
episode_length: 150
train_steps: 2000000
max_buffer_size: 2000000
eval_every: 90000
eval_episodes: 10
gif_episodes: 2
out_dir: runs/supervise_dmc
