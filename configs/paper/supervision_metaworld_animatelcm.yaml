# Paper Table "Policy Learning on MetaWorld with AnimateLCM": as supervision_metaworld_animatediff with the AnimateLCM
# stack, modes vanilla indomain pa ipa (official IPA prior strength with AnimateLCM: 0.2, README).
tasks: [door-close, door-open, window-close, window-open, drawer-close, drawer-open, coffee-push, soccer, button-press]
reward:
  source: tadpole
  composition: {mode: ipa}
  tadpole: {noise_level: null, windows_per_call: 4}
  indomain_dir: runs/indomain
  large: animatelcm  # the AnimateLCM stack (a2a_jax.pretrained.ANIMATELCM)
gif_episodes: 2
out_dir: runs/paper/supervision_metaworld_animatelcm
