# Tiny DreamBooth LoRA for tests and CPU smoke runs (tiny random SD built under out_dir, 16 px stills).
base: dreambooth
animatediff:
  base: ""               # empty: tiny_model builds one under out_dir
  device: cpu
  latent_size: 8           # 16 px stills / VAE factor 2
tiny_model: true
data:
  demos: outputs/quickstart/demos
  stills: 4
  min_gap: 2
lora:
  rank: 4
  alpha: 8
  text_rank: 4
  text_alpha: 8
optim:
  lr: 1.0e-3
steps: 10
batch_size: 2
precision: float32
out_dir: runs/dreambooth_tiny
log_every: 5
ckpt_every: 5
