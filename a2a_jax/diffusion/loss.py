"""ε-prediction denoising loss (paper eq. 1)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from a2a_jax.diffusion.sampling import EpsFn, add_noise
from a2a_jax.diffusion.schedule import NoiseSchedule


def diffusion_loss(
    eps_fn: EpsFn,
    schedule: NoiseSchedule,
    x0: jax.Array,
    cond: Any,
    key: jax.Array,
    *,
    min_snr_gamma: float | None = None,
) -> jax.Array:
    """E_{t, ε} ||ε − ε_θ(x_t, t | cond)||², t ~ U{0, ..., T−1}, mean over all elements. Scalar float32.

    ``min_snr_gamma`` weights each sample by min(SNR_t, γ) / SNR_t (Hang et al. 2023), as the
    official AVDC trainer (γ = 5); ``None`` is the plain L2 loss.
    """
    k_t, k_noise = jax.random.split(key)
    t = jax.random.randint(k_t, (x0.shape[0],), 0, schedule.num_train_timesteps)
    noise = jax.random.normal(k_noise, x0.shape, jnp.float32)
    x_t = add_noise(schedule, x0.astype(jnp.float32), noise, t)
    eps = eps_fn(x_t, t, cond).astype(jnp.float32)
    per_sample = jnp.mean((eps - noise) ** 2, axis=tuple(range(1, x0.ndim)))
    if min_snr_gamma is not None:
        a = schedule.alphas_cumprod[t]
        snr = a / (1.0 - a)
        per_sample = per_sample * jnp.minimum(snr, min_snr_gamma) / snr
    return per_sample.mean()
