"""The denoising loss (paper eq. 1): ε-prediction, or v-prediction for models that predict v."""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp

from a2a_jax import rng
from a2a_jax.diffusion.sampling import add_noise, velocity
from a2a_jax.diffusion.schedule import NoiseSchedule

PREDICTIONS = ("epsilon", "v_prediction")  # what a network outputs (diffusers' prediction_type names)


def draw_noise(key: jax.Array, schedule: NoiseSchedule, shape: tuple[int, ...]) -> tuple[jax.Array, jax.Array]:
    """(t (B,) int32 ~ U{0, ..., T−1}, ε ~ N(0, 1) float32 of ``shape``) for a batch of ``shape[0]`` clips."""
    k_t, k_noise = jax.random.split(key)
    return (jax.random.randint(k_t, (shape[0],), 0, schedule.num_train_timesteps),
            rng.normal(k_noise, shape, jnp.float32))


def diffusion_loss(
    net_fn: Callable[[jax.Array, jax.Array, Any], jax.Array],
    schedule: NoiseSchedule,
    x0: jax.Array,
    cond: Any,
    key: jax.Array,
    *,
    min_snr_gamma: float | None = None,
    prediction: str = "epsilon",
) -> jax.Array:
    """E_{t, ε} ||y − f_θ(x_t, t | cond)||², t and ε from :func:`draw_noise`; see :func:`denoising_loss`."""
    t, noise = draw_noise(key, schedule, x0.shape)
    return denoising_loss(net_fn, schedule, x0, cond, t, noise, min_snr_gamma=min_snr_gamma, prediction=prediction)


def denoising_loss(
    net_fn: Callable[[jax.Array, jax.Array, Any], jax.Array],
    schedule: NoiseSchedule,
    x0: jax.Array,
    cond: Any,
    t: jax.Array,
    noise: jax.Array,
    *,
    min_snr_gamma: float | None = None,
    prediction: str = "epsilon",
) -> jax.Array:
    """||y − f_θ(x_t, t | cond)||² at the given timesteps t (B,) and noise ε (x0's shape), mean over
    all elements. Scalar float32. ``net_fn`` is the network's raw output; its target y is ε
    (``prediction="epsilon"``) or v = sqrt(ᾱ_t) ε − sqrt(1 − ᾱ_t) x0 (``"v_prediction"``).

    ``min_snr_gamma`` weights each sample by min(SNR_t, γ) / SNR_t for ε and min(SNR_t, γ) /
    (SNR_t + 1) for v (Hang et al. 2023: both the x0-loss weight min(SNR_t, γ)), as the official
    AVDC trainer (γ = 5); ``None`` is the plain L2 loss.
    """
    if prediction not in PREDICTIONS:
        raise ValueError(f"prediction must be one of {PREDICTIONS}, got {prediction!r}")
    x0 = x0.astype(jnp.float32)
    x_t = add_noise(schedule, x0, noise, t)
    target = noise if prediction == "epsilon" else velocity(schedule, x0, noise, t)
    out = net_fn(x_t, t, cond).astype(jnp.float32)
    per_sample = jnp.mean((out - target) ** 2, axis=tuple(range(1, x0.ndim)))
    if min_snr_gamma is not None:
        a = schedule.alphas_cumprod[t]
        snr = a / (1.0 - a)
        per_sample = per_sample * jnp.minimum(snr, min_snr_gamma) / (snr if prediction == "epsilon" else snr + 1.0)
    return per_sample.mean()
