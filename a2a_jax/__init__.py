"""a2a-jax: Adapt2Act (ICLR 2025) in JAX.

The package reads like the paper: ``envs`` (MJX MetaWorld / DMC) -> ``data`` -> ``models``
-> ``composition`` -> ``planning`` | ``rewards`` -> ``rl`` -> ``eval``. Foreign packages
(metaworld, dm_control, torch/diffusers) are reached only through the sibling package ``ports``.
"""

__version__ = "0.1.0"

import os as _os

# XLA's CPU fusion emitters (jax 0.10) run MJX's kinematics ~200x slower on the Sawyer models
# (measured: 1.6 s vs 7.6 ms per call on a 2-core CPU); the classic emitters don't. The flag is
# CPU-only, harmless on GPU, and must be set before JAX starts its backend.
if "xla_cpu_use_fusion_emitters" not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + " --xla_cpu_use_fusion_emitters=false").strip()
