"""a2a-jax: Adapt2Act (ICLR 2025) in JAX.

The package reads like the paper: ``envs`` (MJX MetaWorld / DMC) -> ``data`` -> ``models``
-> ``composition`` -> ``planning`` | ``rewards`` -> ``rl`` -> ``eval``. Foreign packages
(metaworld, dm_control, torch/diffusers) are reached only through the sibling package ``ports``.

Importing it changes nothing in the process. Call :func:`setup` once, before JAX's first
computation, for the settings a2a-jax runs best with (the ``a2a`` command, the tests and the
benchmarks do)::

    import a2a_jax
    a2a_jax.setup()
    env = a2a_jax.make_task_env("metaworld-door-open")

The names in ``__all__`` are the public API, imported on first use.
"""

from __future__ import annotations

import importlib

from a2a_jax.runtime import setup, share_accelerator_with_torch

__version__ = "0.1.0"

# public name -> the module that defines it (imported on first access: `import a2a_jax` stays light)
_PUBLIC = {
    "load_config": "a2a_jax.config",
    "State": "a2a_jax.envs.base",
    "Env": "a2a_jax.envs.base",
    "make_task_env": "a2a_jax.envs.registry",
    "action_repeat": "a2a_jax.envs.wrappers",
    "IndomainUNet": "a2a_jax.models.indomain_unet",
    "IndomainUNetConfig": "a2a_jax.models.indomain_unet",
    "make_schedule": "a2a_jax.diffusion.schedule",
    "ddim_sample": "a2a_jax.diffusion.sampling",
    "lcm_sample": "a2a_jax.diffusion.sampling",
    "continued_denoising": "a2a_jax.diffusion.sampling",
    "classifier_free_guidance": "a2a_jax.diffusion.sampling",
    "CompositionConfig": "a2a_jax.composition",
    "compose": "a2a_jax.composition",
    "composed_eps_fn": "a2a_jax.composition",
    "VideoPlanner": "a2a_jax.planning.planner",
    "closed_loop": "a2a_jax.planning.planner",
    "load_prior": "a2a_jax.train.prior",
    "load_run": "a2a_jax.checkpoints",
    "run_grid": "a2a_jax.grid",
}
__all__ = ["__version__", "setup", "share_accelerator_with_torch", *_PUBLIC]  # setup & co: a2a_jax.runtime


def __getattr__(name: str):
    if name in _PUBLIC:
        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'a2a_jax' has no attribute {name!r}")
