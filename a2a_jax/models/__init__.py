"""Flax models, every network of the system: the in-domain latent video UNet (here; also the stand-in
prior's network), the inverse dynamics model (:mod:`.idm`), TD-MPC's TOLD (:mod:`.told`) and I3D
(:mod:`.i3d`, FVD's features)."""

from a2a_jax.models.indomain_unet import (
    IndomainUNet,
    IndomainUNetConfig,
    drop_text,
    eps_fn,
    init_params,
    param_count,
)

__all__ = ["IndomainUNet", "IndomainUNetConfig", "drop_text", "eps_fn", "init_params", "param_count"]
