# a2a train-idm, CPU smoke size: 64 px conv encoder on the tiny demo set (a2a collect config=collect_tiny).
model:
  encoder: conv
  conv:
    image_size: 64
    channels: [16, 32, 64, 64]
    embed_dim: 128
  vc1_path: ""
  hidden: [128]
  action_dim: 4
data:
  path: outputs/demos/tiny
  tasks: null
  policies: null
epochs: 20
batch_size: 32
lr: 1.0e-3
weight_decay: 0.01
grad_clip: 1.0
seed: 0
out_dir: runs/idm_tiny
resume: false
log_every: 20
ckpt_every: 100
keep_checkpoints: 2
