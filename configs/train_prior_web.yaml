# a2a train-prior on the web-like corpus (a2a collect config=collect_corpus_web: 50 tasks x 20
# episodes, many cameras and looks, noisy experts). 16x16 latents as the shipped prior; for 32x32
# latents add prior.codec_factor=2 prior.model.latent_size=32 (its in-domain model:
# indomain_miniature32).
base: train_prior
corpus: outputs/corpus_web
out_dir: runs/prior_web
