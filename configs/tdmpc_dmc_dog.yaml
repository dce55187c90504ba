# Policy supervision on DMC dog walk: TD-MPC dog settings (iterations 8, latent 100, lr 3e-4, batch 2048),
# action repeat 2, 150 agent steps per episode, 2M agent steps, 5 seeds, 512 px frames.
# TADPoLe noise level (noise_level: null) per method from the paper table: in-domain 600, finetune 700, dreambooth 600, pa 700, ipa 500.
base: tdmpc_dmc
tasks: [dmc-dog-walk]
tdmpc:
  iterations: 8
  batch_size: 2048
  lr: 3.0e-4
reward:
  frames: {height: 512, width: 512}  # the env default: camera 0, 512 px
