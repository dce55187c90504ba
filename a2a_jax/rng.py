"""Normal draws of video latents and noise that compile fast: the same values as ``jax.random.normal``,
drawn flat and reshaped. (Small draws, TD-MPC's action noise and the envs' resets, keep ``jax.random``.)

With JAX's default ``jax_threefry_partitionable=True``, ``jax.random.normal(key, shape)`` hashes
an iota over ``shape``; for the N-d shapes of video latents, XLA's CPU backend compiles that for
seconds: a (2, 12, 8, 16, 16, 4) draw took 6.3 s to compile on one core of a 2-core CPU, the same
196,608 values drawn flat 0.7 s (``bench/cpu_programs.py``). The partitionable counter is the element's
linear index, so a flat draw reshaped gives identical values (``tests/test_diffusion.py``). A
program around the draw may still fuse, and so round, its own arithmetic differently (the tiny
in-domain model's training step, jitted without the trainer's XLA options: parameters within 9e-5
after 3 steps), so trained models can differ in their last digits, not in distribution.
"""

from __future__ import annotations

import math
from typing import Sequence

import jax
import jax.numpy as jnp


def normal(key: jax.Array, shape: Sequence[int] = (), dtype=jnp.float32) -> jax.Array:
    """``jax.random.normal(key, shape, dtype)``, value for value, drawn as one flat vector."""
    shape = tuple(shape)
    return jax.random.normal(key, (math.prod(shape),), dtype).reshape(shape)
