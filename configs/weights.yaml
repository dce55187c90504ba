# a2a weights: which paper checkpoints are present under root (defaults: a2a_jax.weights.WeightsConfig)
{}
