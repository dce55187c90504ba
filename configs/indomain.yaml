# In-domain latent video model, paper / official config (Adapt2Act appendix table; AVDC UnetMW_SD).
# 108.84M parameters. `a2a train-indomain [key=value ...]`; dotted keys reach nested sections.
optim:
  ema_power: 0.6667
# The batch of 16 in 4 sequential parts: XLA asks ~129 GiB for the whole batch at once on a GPU
# (61.5 GiB of temporaries on CPU), 15.7 GiB on CPU in 4 parts (docs/gpu.md); the update is the same.
microbatches: 4
