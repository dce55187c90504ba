# Policy supervision on MetaWorld (paper: Table "Policy Supervision on MetaWorld"): TD-MPC with the
# official MetaWorld settings (iterations 6, latent 50, lr 1e-3, batch 512), 200-step episodes with
# action repeat 2, 700k agent steps, eval every 20k steps on 30 episodes, 3 seeds.
# Reward: Video-TADPoLe (context 8, stride 4, noise 700 + U[0, 100), scales 1,000, success bonus 1).
tasks: [door-close, door-open, window-close, window-open, drawer-close, drawer-open, coffee-push, soccer, button-press]
reward:
  source: tadpole  # or ground_truth
  composition: {mode: ipa}  # vanilla | indomain | pa | ipa | finetune | dreambooth
  tadpole: {windows_per_call: 4}
gif_episodes: 2
out_dir: runs/supervise_metaworld
