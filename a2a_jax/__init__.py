"""a2a-jax: Adapt2Act (ICLR 2025) in JAX.

The package reads like the paper: ``envs`` (MJX MetaWorld / DMC) -> ``data`` -> ``models``
-> ``composition`` -> ``planning`` | ``rewards`` -> ``rl`` -> ``eval``. Foreign packages
(metaworld, dm_control, torch/diffusers) are reached only through the sibling package ``ports``.
"""

__version__ = "0.1.0"
