# Policy supervision on DMC humanoid walk (paper: Table "Policy Supervision on Continuous Control"):
# TD-MPC humanoid settings (iterations 12, latent 100, lr 1e-3, batch 512), action repeat 2, episodes of
# 150 agent steps (official cfgs/tasks/humanoid.yaml: 300 / action_repeat), 2M agent steps, 5 seeds.
# TADPoLe noise level (noise_level: null) per method from the paper table: in-domain 600, finetune 700, dreambooth 500, pa 700, ipa 600.
tasks: [dmc-humanoid-walk]
seeds: [1, 2, 3, 4, 5]
tdmpc:
  iterations: 12
  latent_dim: 100
reward:
  source: tadpole  # or ground_truth
  composition: {mode: ipa}  # vanilla | indomain | pa | ipa | finetune | dreambooth
  tadpole: {sparse_scale: 0.0, windows_per_call: 4}
  frames: {height: 480, width: 480, camera: ''}  # the env default: camera 0, 480 px
episode_length: 150
train_steps: 2000000
max_buffer_size: 2000000
eval_every: 90000
eval_episodes: 10
gif_episodes: 2
out_dir: runs/supervise_dmc
