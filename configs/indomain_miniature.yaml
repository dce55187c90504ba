# The miniature benchmark's in-domain model (a2a quickstart): the stand-in prior's frames and latents
# (8 future frames, 16x16x4 latents = 64 px frames in the prior's codec), smaller than the prior.
# v-prediction: at the SD betas' last timesteps an ε model's error reaches x0 multiplied by up to
# 25, and a model trained for minutes on a CPU plans colour noise (docs/miniature.md).
base: indomain_tiny
model:
  frames: 8
  prediction: v_prediction
batch_size: 8
out_dir: runs/indomain_miniature
