# a2a train-prior: the stand-in "internet" prior (a2a_jax.train.prior) on the corpus of
# `a2a collect config=collect_corpus`. The corpus is encoded once (stand-in codec, 64x64 frames ->
# 16x16x4 latents) into <out_dir>/corpus_latents.npz, `clips` clips of 1 + 8 frames are drawn from
# it, the model trains with a2a_jax.train.indomain.train, and the EMA prior is exported to
# <out_dir>/prior (prior.yaml, params.msgpack, metrics.csv, README.md).
optim: {ema_power: 0.6667}
