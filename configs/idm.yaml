# a2a train-idm: inverse dynamics (paper appendix table): MLP on the concatenated embeddings of
# two consecutive frames (2 x 768 = 1,536) -> 4-dim action; AdamW, lr 3e-5, 20 epochs, MSE; on the
# expert + suboptimal mixture of the 7 seen tasks (a2a collect config=collect_idm).
# Official: frozen VC-1 base + one linear layer: model.encoder=vc1 model.vc1_path=DIR model.hidden=[]
model:
  conv:
    image_size: 128
    channels: [32, 64, 128, 128, 256]
