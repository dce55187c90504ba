"""Flax models: the in-domain latent video UNet."""

from a2a_jax.models.indomain_unet import (
    IndomainUNet,
    IndomainUNetConfig,
    drop_text,
    eps_fn,
    init_params,
    param_count,
)

__all__ = ["IndomainUNet", "IndomainUNetConfig", "drop_text", "eps_fn", "init_params", "param_count"]
