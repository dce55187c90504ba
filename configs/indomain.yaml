# In-domain latent video model, paper / official config (Adapt2Act appendix table; AVDC UnetMW_SD).
# 108.84M parameters. `a2a train-indomain [key=value ...]`; dotted keys reach nested sections.
model:
  frames: 8                 # future frames; + 1 conditioning frame
  latent_size: 64           # SD VAE latents of 512x512 frames
  latent_channels: 4
  model_channels: 128
  num_res_blocks: 3
  channel_mult: [1, 2, 4]
  attention_resolutions: [4, 8]
  head_channels: 32
  norm_groups: 32
  dropout: 0.0
  text_dim: 512             # CLIP ViT-B/32 text encoder
  max_text_len: 512
  resampler_depth: 2
  resampler_latents: 64
  resampler_mean_pooled: 4
  resampler_heads: 8
  resampler_head_dim: 64
  cross_attention: false    # not in the official model
schedule:
  kind: linear              # AnimateDiff's DDIM config: linear betas 0.00085 -> 0.012
  beta_start: 0.00085
  beta_end: 0.012
  num_train_timesteps: 1000
optim:
  lr: 1.0e-4
  b1: 0.9
  b2: 0.99                  # AVDC trainer's Adam betas
  weight_decay: 0.0
  grad_clip: 1.0
  ema_decay: 0.99
  ema_every: 10
  ema_start: 100           # EMA = params until here, then ema_pytorch's decay warm-up
  ema_power: 0.6667
sampler:                    # for sample GIFs (official planning: 25 DDIM steps, guidance 2.5)
  num_steps: 25
  eta: 0.0
  guidance: 2.5
  spacing: linspace
  steps_offset: 1
  set_alpha_to_one: false
data:
  path: ""                  # latent cache .npz; empty: synthetic moving blobs
  synthetic_clips: 64
  synthetic_text_len: 8
  text_encoder: ""          # prompt embeddings: "" stand-in; a CLIP ViT-B/32 text folder (ports.clip_text)
steps: 60000
batch_size: 16
text_drop_prob: 0.1
min_snr_gamma: 5.0          # official AVDC trainer; null for plain L2
precision: float32          # or bfloat16 (mixed precision, float32 params)
seed: 0
out_dir: runs/indomain
resume: false
log_every: 50
ckpt_every: 2500
keep_checkpoints: 3
sample_every: 2500
num_samples: 2
