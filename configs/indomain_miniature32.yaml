# The miniature's in-domain model for a prior with 32x32 latents (prior.codec_factor 2 on 64 px
# frames: a2a train-prior config=train_prior_web prior.codec_factor=2 prior.model.latent_size=32).
base: indomain_miniature
model:
  latent_size: 32
out_dir: runs/indomain_miniature32
