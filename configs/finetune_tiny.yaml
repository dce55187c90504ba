# Tiny direct finetuning for tests and CPU smoke runs: a tiny random AnimateDiff built under out_dir
# (VAE factor 2), the quickstart's demos (a2a quickstart), a few steps.
base: finetune
animatediff:
  base: ""               # empty: tiny_model builds one under out_dir
  motion_adapter: ""
  device: cpu
  latent_size: 32          # the quickstart's 64 px demos / VAE factor 2
tiny_model: true
data:
  demos: outputs/quickstart/demos
  clips: 8
  success_only: false
  encode_batch: 4
optim:
  lr: 1.0e-3
steps: 20
batch_size: 2
precision: float32
gradient_checkpointing: false
out_dir: runs/finetune_tiny
log_every: 5
ckpt_every: 10
