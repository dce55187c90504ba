# Paper Table "Policy Supervision on MetaWorld" (AnimateDiff): one run per reward mode, e.g.
#   for m in vanilla indomain pa ipa finetune dreambooth; do a2a supervise config=paper/supervision_metaworld_animatediff reward.composition.mode=$m; done
# (finetune: reward.large.motion_adapter=runs/finetune/motion_adapter; dreambooth: reward.large.dreambooth=runs/dreambooth/lora;
#  ground truth: reward.source=ground_truth). 9 tasks x 3 seeds, TD-MPC official MetaWorld settings.
tasks: [door-close, door-open, window-close, window-open, drawer-close, drawer-open, coffee-push, soccer, button-press]
reward:
  source: tadpole
  composition: {mode: ipa}
  tadpole: {noise_level: null, windows_per_call: 4}
  indomain_dir: runs/indomain
gif_episodes: 2
out_dir: runs/paper/supervision_metaworld_animatediff
