# Tiny DreamBooth LoRA for tests and CPU smoke runs (tiny random SD built under out_dir, 16 px stills).
animatediff:
  device: cpu
tiny_model: true
data:
  demos: outputs/quickstart/demos
  tasks: []
  stills: 4
  min_gap: 2
  seed: 0
identifier: ""
lora:
  rank: 4
  alpha: 8
  unet_targets: [to_q, to_v]
  train_text_encoder: true
  text_rank: 4
  text_alpha: 8
  text_targets: [q_proj, v_proj]
  dropout: 0.0
optim:
  lr: 1.0e-3
  b1: 0.9
  b2: 0.999
  eps: 1.0e-8
  weight_decay: 1.0e-2
  grad_clip: 1.0
steps: 10
batch_size: 2
precision: float32
gradient_checkpointing: false
seed: 0
out_dir: runs/dreambooth_tiny
resume: false
log_every: 5
ckpt_every: 5
keep_checkpoints: 2
