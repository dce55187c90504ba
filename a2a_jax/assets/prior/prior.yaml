config:
  model:
    frames: 8
    latent_size: 16
    latent_channels: 4
    model_channels: 32
    num_res_blocks: 1
    channel_mult:
    - 1
    - 2
    - 2
    attention_resolutions:
    - 2
    - 4
    head_channels: 16
    norm_groups: 8
    dropout: 0.0
    text_dim: 64
    max_text_len: 16
    resampler_depth: 1
    resampler_latents: 8
    resampler_mean_pooled: 2
    resampler_heads: 2
    resampler_head_dim: 32
    cross_attention: true
    prediction: v_prediction
  schedule:
    kind: linear
    beta_start: 0.00085
    beta_end: 0.012
    num_train_timesteps: 1000
  frame_size: 64
  codec_factor: 4
  text_len: 8
step: 18000
params_sha256: 885bc436f26a1018bec145bbffb763acc3ab82516dff4ccc8a6a57e3d79b9376
