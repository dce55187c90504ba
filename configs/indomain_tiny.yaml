# Tiny in-domain model for tests and CPU smoke runs (0.25M parameters, 16x16x4 latents, 3 frames).
base: indomain
microbatches: 1             # the whole batch at once (the paper size's 4 parts are for a GPU's memory)
model:
  frames: 3
  latent_size: 16
  model_channels: 16
  num_res_blocks: 1
  channel_mult: [1, 2]
  attention_resolutions: [2]
  head_channels: 8
  norm_groups: 8
  text_dim: 32
  max_text_len: 16
  resampler_depth: 1
  resampler_latents: 8
  resampler_heads: 2
  resampler_head_dim: 16
optim:
  lr: 1.0e-3
sampler:
  num_steps: 10
data:
  synthetic_clips: 8
  synthetic_text_len: 4
steps: 200
batch_size: 4
out_dir: runs/indomain_tiny
log_every: 20
ckpt_every: 100
keep_checkpoints: 2
sample_every: 100
