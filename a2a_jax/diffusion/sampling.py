"""Forward noising, DDIM / DDPM steps, classifier-free guidance and continued denoising.

Conventions (JAX side):

* Latent videos are channels-last, ``(B, F, h, w, C)``; SD latents have ``C = 4``. Nothing here
  depends on the shape beyond the leading batch axis, so images or scalars work too.
* ``eps_fn(x_t, t, cond) -> eps``: ``x_t`` like the latents, ``t`` int32 ``(B,)``, ``cond`` any
  pytree whose leaves are batch-major (leading axis ``B``). It returns ε̂ shaped like ``x_t``.
* Classifier-free guidance is a wrapper, ``classifier_free_guidance(eps_fn, w, null_cond)``, giving
  ``ε̃ = ε(x, t, ∅) + w · (ε(x, t, c) − ε(x, t, ∅))`` (diffusers' ``guidance_scale``, the paper's α):
  ``w = 1`` is the conditional prediction, ``w = 0`` the unconditional one. ``null_cond(cond)``
  builds the unconditional cond (default: zeros for every leaf). Composition (paper eqs. 2-3)
  plugs in by writing its own ``eps_fn`` that combines several models' predictions.
* DDIM follows diffusers' ``DDIMScheduler.step`` exactly (ε-prediction, no clipping): the step from
  ``t`` goes to ``t - T // num_steps`` whatever the spacing, and a negative previous step uses
  ``final_alpha_cumprod`` (``alphas_cumprod[0]`` unless ``set_alpha_to_one``). Timesteps follow
  ``DDIMScheduler.set_timesteps``. The default, ``spacing="linspace"`` (which ignores
  ``steps_offset``), is what the official Adapt2Act code configures on AnimateDiff's scheduler
  (SD 1.5 scheduler config with ``timestep_spacing="linspace"``, ``beta_schedule="linear"``,
  ``steps_offset=1``, ``clip_sample=False``; SD 1.5's ``set_alpha_to_one`` is False): 25 steps
  visit 999, 957, 916, ..., 42, 0. ``spacing="leading"`` with ``steps_offset=1`` (diffusers'
  SD default) visits 961, 921, ..., 41, 1.

* LCM (AnimateLCM's sampler) follows diffusers' ``LCMScheduler`` (ε-prediction, no clipping): the
  timesteps take ``num_steps`` evenly spaced indices of the ``original_steps`` (50) distillation
  timesteps ``k·(T // original_steps) − 1`` (descending: 4 steps of T = 1000 visit 999, 759, 499,
  259), each step predicts x0, applies the consistency boundary condition ``denoised = c_out·x0 +
  c_skip·x_t`` (``c_skip = σ²/(τ² + σ²)``, ``c_out = τ/√(τ² + σ²)``, σ = 0.5, τ = 10·t) and, except
  after the last step, re-noises ``denoised`` to the next timestep with fresh N(0, I) noise.

Everything is jit-compatible; the loops are ``lax.scan`` so a 25-step sample traces ``eps_fn``
once. Wrap calls in ``jax.jit`` (closing over model parameters) to compile them. An ``eps_fn``
that cannot be traced (a torch model behind DLPack, see ``a2a_jax.composition``) runs with
``jit=False``: the same steps in a Python loop, each step's update jitted, ``eps_fn`` called eagerly.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from a2a_jax import rng
from a2a_jax.config import setting
from a2a_jax.diffusion.schedule import NoiseSchedule

EpsFn = Callable[[jax.Array, jax.Array, Any], jax.Array]
SPACINGS = ("linspace", "leading", "trailing")
SAMPLERS = ("ddim", "lcm")


@dataclasses.dataclass(frozen=True)
class SamplerConfig:
    """Sampling options (defaults: official Adapt2Act planning, guidance for non-finetuned models).
    ``kind``: ``ddim`` (AnimateDiff) or ``lcm`` (AnimateLCM; ``original_steps`` is LCMScheduler's
    ``original_inference_steps``; spacing, eta and the offsets are DDIM's only)."""

    kind: str = setting("ddim", choices=SAMPLERS)  # ddim | lcm (AnimateLCM's multistep sampler)
    num_steps: int = setting(25, min=1)  # sampling steps
    eta: float = setting(0.0, min=0)  # DDIM eta (0: deterministic)
    guidance: float | None = 2.5  # classifier-free guidance weight w; null: the mode's paper default
    spacing: str = setting("linspace", choices=SPACINGS)  # timestep spacing (diffusers' timestep_spacing)
    steps_offset: int = setting(1, min=0)  # added to every timestep (diffusers' steps_offset)
    set_alpha_to_one: bool = False  # final step's alpha_cumprod = 1 (diffusers' set_alpha_to_one)
    original_steps: int = setting(50, min=1)  # LCM: the distillation's original inference steps (diffusers' original_inference_steps)


_SAMPLER_FIELDS = tuple(f.name for f in dataclasses.fields(SamplerConfig) if f.name not in ("kind", "guidance"))


def _per_sample(v: jax.Array, x: jax.Array) -> jax.Array:
    """Scalar or (B,) coefficient -> broadcastable against ``x`` (B, ...)."""
    v = jnp.asarray(v, jnp.float32)
    return v.reshape(v.shape + (1,) * (x.ndim - v.ndim))


def add_noise(schedule: NoiseSchedule, x0: jax.Array, noise: jax.Array, t: jax.Array) -> jax.Array:
    """q(x_t | x_0): ``sqrt(ᾱ_t) x0 + sqrt(1 - ᾱ_t) noise``; ``t`` scalar or (B,) ints."""
    a = _per_sample(schedule.alphas_cumprod[t], x0)
    return jnp.sqrt(a) * x0 + jnp.sqrt(1.0 - a) * noise


def velocity(schedule: NoiseSchedule, x0: jax.Array, noise: jax.Array, t: jax.Array) -> jax.Array:
    """The v-prediction target ``sqrt(ᾱ_t) noise − sqrt(1 − ᾱ_t) x0`` (Salimans & Ho 2022; diffusers'
    ``get_velocity``); ``t`` scalar or (B,) ints."""
    a = _per_sample(schedule.alphas_cumprod[t], x0)
    return jnp.sqrt(a) * noise - jnp.sqrt(1.0 - a) * x0


def eps_from_velocity(schedule: NoiseSchedule, x_t: jax.Array, v: jax.Array, t: jax.Array) -> jax.Array:
    """ε of a v-prediction: ``sqrt(ᾱ_t) v + sqrt(1 − ᾱ_t) x_t``."""
    a = _per_sample(schedule.alphas_cumprod[t], x_t)
    return jnp.sqrt(a) * v + jnp.sqrt(1.0 - a) * x_t


def predict_x0(schedule: NoiseSchedule, x_t: jax.Array, eps: jax.Array, t: jax.Array) -> jax.Array:
    a = _per_sample(schedule.alphas_cumprod[t], x_t)
    return (x_t - jnp.sqrt(1.0 - a) * eps) / jnp.sqrt(a)


def ddim_step(
    schedule: NoiseSchedule,
    x_t: jax.Array,
    eps: jax.Array,
    t: jax.Array,
    t_prev: jax.Array,
    *,
    eta: float = 0.0,
    noise: jax.Array | None = None,
    final_alpha_cumprod: float = 1.0,
) -> jax.Array:
    """One DDIM step x_t -> x_{t_prev} (Song et al. eq. 12). ``t_prev < 0`` uses ``final_alpha_cumprod``.

    With ``eta > 0`` pass ``noise`` ~ N(0, I) shaped like ``x_t``.
    """
    if eta > 0 and noise is None:
        raise ValueError(f"ddim_step with eta={eta} needs noise")
    eps = eps.astype(x_t.dtype)
    a_t = _per_sample(schedule.alphas_cumprod[t], x_t)
    t_prev = jnp.asarray(t_prev)
    a_prev = jnp.where(t_prev >= 0, schedule.alphas_cumprod[jnp.maximum(t_prev, 0)], final_alpha_cumprod)
    a_prev = _per_sample(a_prev, x_t)
    x0 = (x_t - jnp.sqrt(1.0 - a_t) * eps) / jnp.sqrt(a_t)
    std = eta * jnp.sqrt((1.0 - a_prev) / (1.0 - a_t) * (1.0 - a_t / a_prev))
    x_prev = jnp.sqrt(a_prev) * x0 + jnp.sqrt(jnp.maximum(1.0 - a_prev - std**2, 0.0)) * eps
    return x_prev + std * noise if eta > 0 else x_prev


def ddpm_step(
    schedule: NoiseSchedule, x_t: jax.Array, eps: jax.Array, t: jax.Array, noise: jax.Array | None = None
) -> jax.Array:
    """Ancestral DDPM step x_t -> x_{t-1} with the posterior variance β̃_t (diffusers' "fixed_small").

    ``noise`` ~ N(0, I) is added where ``t > 0``; without it the posterior mean is returned.
    """
    t = jnp.asarray(t)
    a_t = _per_sample(schedule.alphas_cumprod[t], x_t)
    a_prev = _per_sample(jnp.where(t > 0, schedule.alphas_cumprod[jnp.maximum(t - 1, 0)], 1.0), x_t)
    beta = 1.0 - a_t / a_prev
    x0 = (x_t - jnp.sqrt(1.0 - a_t) * eps.astype(x_t.dtype)) / jnp.sqrt(a_t)
    mean = (jnp.sqrt(a_prev) * beta * x0 + jnp.sqrt(1.0 - beta) * (1.0 - a_prev) * x_t) / (1.0 - a_t)
    if noise is None:
        return mean
    var = jnp.maximum((1.0 - a_prev) / (1.0 - a_t) * beta, 1e-20)
    return mean + jnp.where(_per_sample(t, x_t) > 0, jnp.sqrt(var), 0.0) * noise


def zeros_like_cond(cond: Any) -> Any:
    return jax.tree.map(jnp.zeros_like, cond)


def classifier_free_guidance(eps_fn: EpsFn, guidance: float, null_cond: Callable[[Any], Any] | None = None) -> EpsFn:
    """Classifier-free guidance: ``ε_u + guidance · (ε_c − ε_u)``, one batched call of ``eps_fn``.

    ``null_cond(cond)`` gives the unconditional cond (default: all leaves zero). Every cond leaf
    and ``t`` must have the batch axis first; they are stacked as ``[null; cond]``.
    """
    null_cond = null_cond or zeros_like_cond

    def guided(x_t: jax.Array, t: jax.Array, cond: Any) -> jax.Array:
        both = jax.tree.map(lambda u, c: jnp.concatenate([u, c]), null_cond(cond), cond)
        eps = eps_fn(jnp.concatenate([x_t, x_t]), jnp.concatenate([t, t]), both)
        eps_u, eps_c = jnp.split(eps, 2)
        return eps_u + guidance * (eps_c - eps_u)

    return guided


def ddim_timesteps(
    num_train_timesteps: int, num_steps: int, *, spacing: str = "linspace", steps_offset: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """(timesteps, previous timesteps), int32 (num_steps,), as diffusers' DDIMScheduler visits them."""
    T = num_train_timesteps
    if not 1 <= num_steps <= T:
        raise ValueError(f"num_steps must be in [1, {T}], got {num_steps}")
    if spacing == "linspace":
        ts = np.linspace(0, T - 1, num_steps).round()[::-1].astype(np.int64)
    elif spacing == "leading":
        ts = (np.arange(num_steps) * (T // num_steps))[::-1].astype(np.int64) + steps_offset
    elif spacing == "trailing":
        ts = np.round(np.arange(T, 0, -T / num_steps)).astype(np.int64) - 1
    else:
        raise ValueError(f"unknown timestep spacing {spacing!r}; expected one of {SPACINGS}")
    if ts.max() >= T or ts.min() < 0:
        raise ValueError(
            f"{spacing!r} spacing with {num_steps} steps and steps_offset={steps_offset} "
            f"visits t={int(ts.max())}, outside [0, {T - 1}]"
        )
    return ts.astype(np.int32), (ts - T // num_steps).astype(np.int32)


def _ddim_update(schedule, x, eps, t, t_prev, key, final_alpha_cumprod, eta):
    """One sampler step after ε̂: fresh noise from ``key`` when ``eta > 0``, then ``ddim_step``."""
    noise = rng.normal(key, x.shape, x.dtype) if eta > 0 else None
    return ddim_step(schedule, x, eps, t, t_prev, eta=eta, noise=noise, final_alpha_cumprod=final_alpha_cumprod)


_ddim_update_jit = jax.jit(_ddim_update, static_argnames="eta")


def ddim_loop(
    eps_fn: EpsFn,
    schedule: NoiseSchedule,
    x: jax.Array,
    cond: Any,
    timesteps: np.ndarray,
    prev_timesteps: np.ndarray,
    *,
    eta: float = 0.0,
    key: jax.Array | None = None,
    final_alpha_cumprod: float = 1.0,
    jit: bool = True,
) -> jax.Array:
    """DDIM over the given (t, t_prev) pairs, starting from ``x`` = x_{timesteps[0]}.

    ``jit=True``: one ``lax.scan`` (traceable). ``jit=False``: a Python loop calling ``eps_fn``
    eagerly and a jitted update per step, for eps functions JAX cannot trace; same steps, same
    noise draws, so both give the same samples for a JAX ``eps_fn``.
    """
    if eta > 0 and key is None:
        raise ValueError(f"DDIM with eta={eta} needs a PRNG key")
    B = x.shape[0]
    keys = jax.random.split(key if key is not None else jax.random.key(0), len(timesteps))
    final_alpha_cumprod = jnp.asarray(final_alpha_cumprod, jnp.float32)

    if not jit:
        for i, (t, t_prev) in enumerate(zip(timesteps.tolist(), prev_timesteps.tolist())):
            eps = eps_fn(x, jnp.full((B,), t, jnp.int32), cond)
            x = _ddim_update_jit(schedule, x, eps, t, t_prev, keys[i], final_alpha_cumprod, eta=eta)
        return x

    def body(x, step):
        t, t_prev, k = step
        eps = eps_fn(x, jnp.full((B,), t, jnp.int32), cond)
        return _ddim_update(schedule, x, eps, t, t_prev, k, final_alpha_cumprod, eta), None

    x, _ = jax.lax.scan(body, x, (jnp.asarray(timesteps), jnp.asarray(prev_timesteps), keys))
    return x


def sample(
    eps_fn: EpsFn,
    schedule: NoiseSchedule,
    x_T: jax.Array,
    cond: Any,
    sampler: SamplerConfig,
    *,
    null_cond: Callable[[Any], Any] | None = None,
    key: jax.Array | None = None,
    noise: jax.Array | None = None,
    jit: bool = True,
) -> jax.Array:
    """x_0 from x_T ~ N(0, I) (B, ...) with ``sampler`` (DDIM or LCM): the one sampling entry point.
    ``sampler.guidance=None`` uses ``eps_fn`` as is; a number wraps it in ``classifier_free_guidance(eps_fn, guidance,
    null_cond)``. ``key``: DDIM's noise when ``eta > 0``, LCM's re-noising draws (``noise``
    (num_steps − 1, B, ...) given instead, e.g. a torch generator's, matches diffusers).
    ``jit=False`` for an ``eps_fn`` JAX cannot trace (see ``ddim_loop``); don't wrap that call in ``jax.jit``."""
    if sampler.guidance is not None:
        eps_fn = classifier_free_guidance(eps_fn, sampler.guidance, null_cond)
    if sampler.kind == "lcm":
        return _lcm(eps_fn, schedule, x_T, cond, sampler, key, noise, jit)
    ts, prev = ddim_timesteps(schedule.num_train_timesteps, sampler.num_steps, spacing=sampler.spacing,
                              steps_offset=sampler.steps_offset)
    final = 1.0 if sampler.set_alpha_to_one else schedule.alphas_cumprod[0]
    return ddim_loop(eps_fn, schedule, x_T, cond, ts, prev, eta=sampler.eta, key=key, final_alpha_cumprod=final,
                     jit=jit)


def ddim_sample(eps_fn: EpsFn, schedule: NoiseSchedule, x_T: jax.Array, cond: Any, *, guidance: float | None = None,
                **kw) -> jax.Array:
    """:func:`sample` with DDIM; ``kw``: SamplerConfig's DDIM fields (num_steps 25, eta, spacing,
    steps_offset, set_alpha_to_one) and sample's keywords (null_cond, key, jit)."""
    options = {k: kw.pop(k) for k in list(kw) if k in _SAMPLER_FIELDS}
    return sample(eps_fn, schedule, x_T, cond, SamplerConfig("ddim", guidance=guidance, **options), **kw)


def lcm_timesteps(num_train_timesteps: int, num_steps: int, original_steps: int = 50) -> np.ndarray:
    """int32 (num_steps,) timesteps as diffusers' ``LCMScheduler.set_timesteps`` visits them."""
    T = num_train_timesteps
    if not 1 <= original_steps <= T:
        raise ValueError(f"original_steps must be in [1, {T}], got {original_steps}")
    if not 1 <= num_steps <= original_steps:
        raise ValueError(f"LCM num_steps must be in [1, original_steps={original_steps}], got {num_steps}")
    origin = (np.arange(1, original_steps + 1) * (T // original_steps) - 1)[::-1]
    return origin[np.floor(np.linspace(0, original_steps, num_steps, endpoint=False)).astype(np.int64)].astype(np.int32)


def lcm_boundary_scalings(t: jax.Array, timestep_scaling: float = 10.0, sigma_data: float = 0.5):
    """``(c_skip, c_out)`` of the consistency model's boundary condition at timestep(s) ``t``."""
    scaled = jnp.asarray(t, jnp.float32) * timestep_scaling
    return sigma_data**2 / (scaled**2 + sigma_data**2), scaled / jnp.sqrt(scaled**2 + sigma_data**2)


def lcm_step(schedule: NoiseSchedule, x_t: jax.Array, eps: jax.Array, t: jax.Array, t_next: jax.Array,
             noise: jax.Array | None) -> tuple[jax.Array, jax.Array]:
    """One LCM step from ``t``: ``(x_{t_next}, denoised)``; ``noise=None`` (the last step) returns
    ``denoised`` as the next sample, as ``LCMScheduler.step`` does."""
    a_t = _per_sample(schedule.alphas_cumprod[t], x_t)
    x0 = (x_t - jnp.sqrt(1.0 - a_t) * eps.astype(x_t.dtype)) / jnp.sqrt(a_t)
    c_skip, c_out = (_per_sample(c, x_t) for c in lcm_boundary_scalings(t))
    denoised = c_out * x0 + c_skip * x_t
    if noise is None:
        return denoised, denoised
    a_next = _per_sample(schedule.alphas_cumprod[t_next], x_t)
    return jnp.sqrt(a_next) * denoised + jnp.sqrt(1.0 - a_next) * noise, denoised


_lcm_step_jit = jax.jit(lcm_step)


def lcm_sample(eps_fn: EpsFn, schedule: NoiseSchedule, x_T: jax.Array, cond: Any, *, num_steps: int = 4,
               guidance: float | None = None, **kw) -> jax.Array:
    """:func:`sample` with multistep LCM; ``kw``: ``original_steps`` and sample's keywords (null_cond,
    key, noise, jit)."""
    options = {k: kw.pop(k) for k in list(kw) if k in _SAMPLER_FIELDS}
    return sample(eps_fn, schedule, x_T, cond, SamplerConfig("lcm", num_steps, guidance=guidance, **options), **kw)


def _lcm(eps_fn: EpsFn, schedule: NoiseSchedule, x_T: jax.Array, cond: Any, sampler: SamplerConfig,
         key: jax.Array | None, noise: jax.Array | None, jit: bool) -> jax.Array:
    """LCM's steps: re-noising draws from ``noise`` when given, else ``normal(fold_in(key, i))`` for step i."""
    num_steps = sampler.num_steps
    ts = lcm_timesteps(schedule.num_train_timesteps, num_steps, sampler.original_steps)
    if noise is None and num_steps > 1:
        if key is None:
            raise ValueError(f"LCM with {num_steps} steps re-noises between steps: pass key (or noise)")
        noise = jnp.stack([rng.normal(jax.random.fold_in(key, i), x_T.shape, x_T.dtype)
                           for i in range(num_steps - 1)])
    if noise is not None and tuple(noise.shape) != (num_steps - 1, *x_T.shape):
        raise ValueError(f"noise must be {(num_steps - 1, *x_T.shape)}, got {tuple(noise.shape)}")
    B, x = x_T.shape[0], x_T
    step = lcm_step if jit else _lcm_step_jit
    for i, t in enumerate(ts.tolist()):
        eps = eps_fn(x, jnp.full((B,), t, jnp.int32), cond)
        last = i == num_steps - 1
        x, _ = step(schedule, x, eps, t, t if last else int(ts[i + 1]), None if last else noise[i])
    return x


def continued_denoising(
    eps_fn: EpsFn,
    schedule: NoiseSchedule,
    x0: jax.Array,
    cond: Any,
    *,
    key: jax.Array,
    noise_level: int = 700,
    num_steps: int = 10,
    eta: float = 0.0,
    guidance: float | None = None,
    null_cond: Callable[[Any], Any] | None = None,
    jit: bool = True,
) -> tuple[jax.Array, jax.Array]:
    """Noises a real clip ``x0`` to ``t = noise_level`` and denoises it back with DDIM.

    Visits t = noise_level · k / num_steps for k = num_steps..1, then steps to ᾱ = 1 (a clean
    estimate). Returns ``(denoised, noised)``; the noise is ``normal(split(key)[0], x0.shape)``.
    ``jit=False`` as in ``ddim_loop``.
    """
    T = schedule.num_train_timesteps
    if not 1 <= noise_level < T:
        raise ValueError(f"noise_level must be in [1, {T - 1}], got {noise_level}")
    if not 1 <= num_steps <= noise_level:
        raise ValueError(f"num_steps must be in [1, noise_level={noise_level}], got {num_steps}")
    if guidance is not None:
        eps_fn = classifier_free_guidance(eps_fn, guidance, null_cond)
    k_noise, k_sample = jax.random.split(key)
    x_t = add_noise(schedule, x0, rng.normal(k_noise, x0.shape, x0.dtype), noise_level)
    ts = np.round(noise_level * np.arange(num_steps, 0, -1) / num_steps).astype(np.int32)
    prev = np.append(ts[1:], -1).astype(np.int32)
    x = ddim_loop(eps_fn, schedule, x_t, cond, ts, prev, eta=eta, key=k_sample, final_alpha_cumprod=1.0, jit=jit)
    return x, x_t
