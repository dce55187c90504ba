# Tiny direct finetuning for tests and CPU smoke runs: a tiny random AnimateDiff built under out_dir
# (VAE factor 2), the quickstart's demos (a2a quickstart), a few steps.
animatediff:
  device: cpu
tiny_model: true
data:
  demos: outputs/quickstart/demos
  cache: ""
  clips: 8
  frames: 8
  tasks: []
  success_only: false
  encode_batch: 4
  seed: 0
optim:
  lr: 1.0e-3
  b1: 0.9
  b2: 0.999
  eps: 1.0e-8
  weight_decay: 1.0e-2
  grad_clip: 1.0
steps: 20
batch_size: 2
text_drop_prob: 0.1
precision: float32
gradient_checkpointing: false
seed: 0
out_dir: runs/finetune_tiny
resume: false
log_every: 5
ckpt_every: 10
keep_checkpoints: 2
