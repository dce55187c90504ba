# a2a train-idm: inverse dynamics (paper appendix table): MLP on the concatenated embeddings of
# two consecutive frames (2 x 768 = 1,536) -> 4-dim action; AdamW, lr 3e-5, 20 epochs, MSE; on the
# expert + suboptimal mixture of the 7 seen tasks (a2a collect config=collect_idm).
# Official: frozen VC-1 base + one linear layer: model.encoder=vc1 model.vc1_path=DIR model.hidden=[]
model:
  encoder: conv            # conv (trained jointly, no weights needed) | vc1 (frozen, local checkpoint)
  conv:
    image_size: 128
    channels: [32, 64, 128, 128, 256]
    embed_dim: 768
  vit:                     # VC-1 base = ViT-B/16 at 224 px
    image_size: 224
    patch: 16
    width: 768
    depth: 12
    heads: 12
    mlp_ratio: 4.0
  vc1_path: ""             # folder holding vc1_vitb.pth
  hidden: [512]
  action_dim: 4
data:
  path: outputs/demos/idm
  tasks: null              # null: every task in the dataset
  policies: null           # null: expert + suboptimal
epochs: 20
batch_size: 64
lr: 3.0e-5
weight_decay: 0.01
grad_clip: 1.0
seed: 0
out_dir: runs/idm
resume: false
log_every: 50
ckpt_every: 1000
keep_checkpoints: 2
