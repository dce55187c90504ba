# a2a train-idm, CPU smoke size: 64 px conv encoder on the tiny demo set (a2a collect config=collect_tiny).
base: idm
model:
  conv:
    image_size: 64
    channels: [16, 32, 64, 64]
    embed_dim: 128
  hidden: [128]
data:
  path: outputs/demos/tiny
batch_size: 32
lr: 1.0e-3
out_dir: runs/idm_tiny
log_every: 20
ckpt_every: 100
