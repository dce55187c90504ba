# Paper Table "Policy Supervision on DMC" (dog walking): one run per reward mode, e.g.
#   a2a supervise config=paper/supervision_dmc_dog reward.composition.mode=ipa reward.indomain_dir=runs/indomain_dog
tasks: [dmc-dog-walk]
seeds: [1, 2, 3, 4, 5]
tdmpc: {iterations: 8, batch_size: 2048, lr: 0.0003, latent_dim: 100}
reward:
  source: tadpole
  composition: {mode: ipa}
  tadpole: {noise_level: null, sparse_scale: 0.0, windows_per_call: 4}
  frames: {camera: ''}
episode_length: 150
train_steps: 2000000
max_buffer_size: 2000000
eval_every: 90000
eval_episodes: 10
gif_episodes: 2
out_dir: runs/supervise_dmc
