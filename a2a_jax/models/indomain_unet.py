"""The small in-domain latent video model: an AVDC-style 3D UNet over Stable Diffusion latents.

Layout follows the official Adapt2Act model (AVDC's ``UnetMW_SD``: guided-diffusion's UNet with
``dims=3``), channels-last:

* input: the noisy future latents ``x_t`` (B, F, h, w, 4) with the conditioning frame's latent
  (B, h, w, 4) concatenated on channels to every frame -> (B, F, h, w, 8);
* pseudo-3D convolutions (3x3 per frame, then 3 taps over frames) mix space and time;
  down/upsampling act on (h, w) only;
* attention blocks attend over the h·w positions of each frame (GroupNorm per frame), at the
  downsampling rates in ``attention_resolutions`` and in the middle;
* timestep: sinusoidal embedding -> MLP (4·model_channels); text: token embeddings (B, L, D)
  (official: CLIP ViT-B/32 ``last_hidden_state``, D = 512) -> Perceiver resampler (2 layers,
  64 + 4 latents) -> linear -> mean over latents, added to the timestep embedding. With
  ``cross_attention=True`` each attention block also cross-attends to the resampler's latents
  (not in the official model).

The unconditional (classifier-free) input is ``text_emb * 0``, as in the official code.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import flax.linen as nn
import jax
import jax.numpy as jnp

from a2a_jax.config import setting
from a2a_jax.diffusion.loss import PREDICTIONS
from a2a_jax.diffusion.sampling import eps_from_velocity
from a2a_jax.diffusion.schedule import NoiseSchedule


@dataclasses.dataclass(frozen=True)
class IndomainUNetConfig:
    frames: int = setting(8, min=1)  # future frames F (the conditioning frame comes separately)
    latent_size: int = setting(64, min=1)  # h = w of the latents
    latent_channels: int = setting(4, min=1)  # channels of the latents (SD VAE: 4)
    model_channels: int = setting(128, min=1)  # UNet base width
    num_res_blocks: int = setting(3, min=1)  # residual blocks per resolution
    channel_mult: tuple[int, ...] = setting((1, 2, 4), min=1)  # width multiplier per resolution
    attention_resolutions: tuple[int, ...] = setting((4, 8), min=1)  # downsampling rates with attention
    head_channels: int = setting(32, min=1)  # channels per attention head
    norm_groups: int = setting(32, min=1)  # GroupNorm groups
    dropout: float = setting(0.0, min=0, max=1)  # dropout in the residual blocks
    text_dim: int = setting(512, min=1)  # text embedding width (CLIP ViT-B/32: 512)
    max_text_len: int = setting(512, min=1)  # longest text embedding sequence
    resampler_depth: int = setting(2, min=1)  # perceiver resampler layers over the text
    resampler_latents: int = setting(64, min=1)  # resampler output tokens
    resampler_mean_pooled: int = setting(4, min=0)  # mean-pooled text tokens added to the resampler's
    resampler_heads: int = setting(8, min=1)  # resampler attention heads
    resampler_head_dim: int = setting(64, min=1)  # resampler channels per head
    cross_attention: bool = False  # cross-attention to the text in the UNet blocks (not in the official model)
    prediction: str = setting("epsilon", choices=PREDICTIONS)  # network output (official: epsilon);
    # eps_fn hands ε to samplers and composition either way


def timestep_embedding(t: jax.Array, dim: int, max_period: float = 10000.0) -> jax.Array:
    """(B,) -> (B, dim) sinusoidal features, ``[cos, sin]`` halves (guided-diffusion order)."""
    half = dim // 2
    freqs = jnp.exp(-math.log(max_period) * jnp.arange(half, dtype=jnp.float32) / half)
    args = t.astype(jnp.float32)[:, None] * freqs[None]
    return jnp.concatenate([jnp.cos(args), jnp.sin(args)], axis=-1)


class GroupNorm(nn.Module):
    """GroupNorm computed in float32 (statistics over everything but batch and the group)."""

    groups: int
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, x):
        return nn.GroupNorm(num_groups=self.groups, epsilon=1e-5)(x.astype(jnp.float32)).astype(self.dtype)


def _dirac(key, shape, dtype=jnp.float32):
    """Temporal kernel (3, 1, C, C) initialised to the identity (AVDC's ``dirac_``)."""
    return jnp.zeros(shape, dtype).at[shape[0] // 2, 0].set(jnp.eye(shape[2], shape[3], dtype=dtype))


class Conv3d(nn.Module):
    """AVDC's pseudo-3D convolution: a 3x3 conv per frame (stride on h, w), then a 3-tap
    temporal conv over frames (zero-padded, identity-initialised). (B, F, H, W, C) -> (B, F, H', W', out)."""

    features: int
    stride: int = 1
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, x):
        B, F, H, W, C = x.shape
        pad = ((1, 1), (1, 1))
        x = nn.Conv(self.features, (3, 3), (self.stride,) * 2, pad, dtype=self.dtype, name="spatial")(x.reshape(B * F, H, W, C))
        _, H, W, C = x.shape
        x = nn.Conv(C, (3, 1), padding=((1, 1), (0, 0)), kernel_init=_dirac, dtype=self.dtype, name="temporal")(
            x.reshape(B, F, H * W, C)
        )
        return x.reshape(B, F, H, W, C)


class ResBlock(nn.Module):
    out_channels: int
    groups: int
    dropout: float
    dtype: Any

    @nn.compact
    def __call__(self, x, emb, train: bool):
        h = Conv3d(self.out_channels, dtype=self.dtype)(nn.silu(GroupNorm(self.groups, self.dtype)(x)))
        h = h + nn.Dense(self.out_channels, dtype=self.dtype)(nn.silu(emb))[:, None, None, None, :]
        h = nn.silu(GroupNorm(self.groups, self.dtype)(h))
        h = nn.Dropout(self.dropout, deterministic=not train)(h)
        h = Conv3d(self.out_channels, dtype=self.dtype)(h)
        if x.shape[-1] != self.out_channels:
            x = nn.Conv(self.out_channels, (1, 1, 1), dtype=self.dtype, name="skip")(x)
        return x + h


def attend(q, k, v):
    """(N, Lq, H, d), (N, Lk, H, d) -> (N, Lq, H, d); softmax in float32."""
    logits = jnp.einsum("nqhd,nkhd->nhqk", q, k).astype(jnp.float32) / math.sqrt(q.shape[-1])
    return jnp.einsum("nhqk,nkhd->nqhd", jax.nn.softmax(logits, axis=-1).astype(v.dtype), v)


class FrameAttention(nn.Module):
    """Self-attention over the h·w positions of each frame; optional cross-attention to ``context``."""

    head_channels: int
    groups: int
    cross_attention: bool
    dtype: Any

    @nn.compact
    def __call__(self, x, context):
        B, F, H, W, C = x.shape
        heads = C // self.head_channels
        tokens = x.reshape(B * F, H * W, C)
        qkv = nn.Dense(3 * C, dtype=self.dtype, name="qkv")(GroupNorm(self.groups, self.dtype)(tokens))
        q, k, v = jnp.moveaxis(qkv.reshape(B * F, H * W, heads, 3, self.head_channels), 3, 0)
        tokens = tokens + nn.Dense(C, dtype=self.dtype, name="proj_out")(attend(q, k, v).reshape(B * F, H * W, C))
        if self.cross_attention:
            ctx = jnp.repeat(context, F, axis=0)  # (B·F, M, D)
            q = nn.Dense(C, use_bias=False, dtype=self.dtype, name="cross_q")(nn.LayerNorm(dtype=self.dtype)(tokens))
            kv = nn.Dense(2 * C, use_bias=False, dtype=self.dtype, name="cross_kv")(ctx)
            k, v = jnp.split(kv.reshape(B * F, -1, heads, 2 * self.head_channels), 2, axis=-1)
            q = q.reshape(B * F, H * W, heads, self.head_channels)
            out = attend(q, k, v).reshape(B * F, H * W, C)
            tokens = tokens + nn.Dense(C, dtype=self.dtype, name="cross_out")(out)
        return tokens.reshape(B, F, H, W, C)


def l2_normalize(a: jax.Array, eps: float = 1e-12) -> jax.Array:
    """a / |a| over the last axis in float32, as F.normalize for |a| >= eps, and 0 (with gradient 0)
    below: dropped (zero) text gives zero keys, where F.normalize's gradient is 1/eps and
    jnp.linalg.norm's is 0/0."""
    ss = jnp.sum(jnp.square(a.astype(jnp.float32)), axis=-1, keepdims=True)
    live = ss >= eps * eps
    return jnp.where(live, a * jax.lax.rsqrt(jnp.where(live, ss, 1.0)), 0.0)


class PerceiverAttention(nn.Module):
    heads: int
    head_dim: int
    dtype: Any

    @nn.compact
    def __call__(self, x, latents):
        D = x.shape[-1]
        inner = self.heads * self.head_dim
        x, latents = nn.LayerNorm(name="norm")(x), nn.LayerNorm(name="norm_latents")(latents)
        q = nn.Dense(inner, use_bias=False, dtype=self.dtype, name="to_q")(latents)
        kv = nn.Dense(2 * inner, use_bias=False, dtype=self.dtype, name="to_kv")(jnp.concatenate([x, latents], 1))
        k, v = jnp.split(kv, 2, axis=-1)
        split = lambda a: a.reshape(a.shape[0], a.shape[1], self.heads, self.head_dim)
        q, k, v = split(q), split(k), split(v)
        q, k = l2_normalize(q), l2_normalize(k)
        q = q * self.param("q_scale", nn.initializers.ones, (self.head_dim,))
        k = k * self.param("k_scale", nn.initializers.ones, (self.head_dim,))
        logits = jnp.einsum("bqhd,bkhd->bhqk", q, k) * 8.0  # qk-RMSNorm attention, fixed scale 8
        out = jnp.einsum("bhqk,bkhd->bqhd", jax.nn.softmax(logits, axis=-1), v.astype(jnp.float32))
        out = nn.Dense(D, use_bias=False, dtype=self.dtype, name="to_out")(out.reshape(*out.shape[:2], inner))
        return nn.LayerNorm(name="out_norm")(out)


class PerceiverResampler(nn.Module):
    """Text tokens (B, L, D) -> (B, mean_pooled + num_latents, D) latents (imagen-pytorch style;
    its feed-forward LayerNorms have a gain and no bias)."""

    depth: int
    num_latents: int
    mean_pooled: int
    heads: int
    head_dim: int
    max_len: int
    dtype: Any

    @nn.compact
    def __call__(self, x):
        B, L, D = x.shape
        x_pos = x + nn.Embed(self.max_len, D, name="pos_emb")(jnp.arange(L))
        latents = self.param("latents", nn.initializers.normal(1.0), (self.num_latents, D))
        latents = jnp.broadcast_to(latents, (B, self.num_latents, D))
        pooled = nn.Dense(D * self.mean_pooled, name="mean_pooled")(nn.LayerNorm(use_bias=False)(x.mean(axis=1)))
        latents = jnp.concatenate([pooled.reshape(B, self.mean_pooled, D), latents], axis=1)
        for i in range(self.depth):
            latents = latents + PerceiverAttention(self.heads, self.head_dim, self.dtype, name=f"attn_{i}")(x_pos, latents)
            h = nn.Dense(4 * D, use_bias=False, dtype=self.dtype, name=f"ff_{i}_in")(nn.LayerNorm(use_bias=False)(latents))
            h = nn.Dense(D, use_bias=False, dtype=self.dtype, name=f"ff_{i}_out")(nn.LayerNorm(use_bias=False)(nn.gelu(h, approximate=False)))
            latents = latents + h
        return latents.astype(jnp.float32)


class IndomainUNet(nn.Module):
    """ε_θ(x_t, t | cond_frame, text): (B, F, h, w, 4) noisy latents -> (B, F, h, w, 4) float32 ε̂."""

    config: IndomainUNetConfig
    dtype: Any = jnp.float32

    def check_inputs(self, x_t, t, cond_frame, text_emb) -> None:
        c = self.config
        want = (c.frames, c.latent_size, c.latent_size, c.latent_channels)
        if x_t.ndim != 5 or tuple(x_t.shape[1:]) != want:
            raise ValueError(f"x_t must be (B, F, h, w, C) = (B, {', '.join(map(str, want))}) channels-last latents, got {tuple(x_t.shape)}")
        B = x_t.shape[0]
        if tuple(cond_frame.shape) != (B, *want[1:]):
            raise ValueError(f"cond_frame must be (B, h, w, C) = {(B, *want[1:])}, got {tuple(cond_frame.shape)}")
        if text_emb.ndim != 3 or text_emb.shape[0] != B or text_emb.shape[2] != c.text_dim:
            raise ValueError(f"text_emb must be (B, L, D) = ({B}, L, {c.text_dim}), got {tuple(text_emb.shape)}")
        if text_emb.shape[1] > c.max_text_len:
            raise ValueError(f"text_emb has {text_emb.shape[1]} tokens, more than max_text_len={c.max_text_len}")
        if tuple(jnp.shape(t)) != (B,):
            raise ValueError(f"t must be (B,) = ({B},), got {tuple(jnp.shape(t))}")

    @nn.compact
    def __call__(self, x_t, t, cond_frame, text_emb, train: bool = False):
        self.check_inputs(x_t, t, cond_frame, text_emb)
        c, dt = self.config, self.dtype
        mc, emb_dim = c.model_channels, 4 * c.model_channels
        res = lambda ch, name: ResBlock(ch, c.norm_groups, c.dropout, dt, name=name)
        attn = lambda name: FrameAttention(c.head_channels, c.norm_groups, c.cross_attention, dt, name=name)

        emb = nn.Dense(emb_dim, dtype=dt, name="time_in")(timestep_embedding(t, mc))
        emb = nn.Dense(emb_dim, dtype=dt, name="time_out")(nn.silu(emb))
        context = PerceiverResampler(
            c.resampler_depth, c.resampler_latents, c.resampler_mean_pooled, c.resampler_heads,
            c.resampler_head_dim, c.max_text_len, dt, name="text_resampler",
        )(text_emb.astype(jnp.float32))
        emb = emb + nn.Dense(emb_dim, dtype=dt, name="text_proj")(context).mean(axis=1)

        frame = jnp.broadcast_to(cond_frame[:, None], x_t.shape)
        h = Conv3d(c.channel_mult[0] * mc, dtype=dt, name="conv_in")(jnp.concatenate([x_t, frame], -1).astype(dt))
        skips, ds = [h], 1
        for level, mult in enumerate(c.channel_mult):
            for i in range(c.num_res_blocks):
                h = res(mult * mc, f"down_{level}_res_{i}")(h, emb, train)
                if ds in c.attention_resolutions:
                    h = attn(f"down_{level}_attn_{i}")(h, context)
                skips.append(h)
            if level != len(c.channel_mult) - 1:
                h = Conv3d(h.shape[-1], 2, dt, name=f"down_{level}_downsample")(h)
                skips.append(h)
                ds *= 2
        h = res(h.shape[-1], "mid_res_0")(h, emb, train)
        h = attn("mid_attn")(h, context)
        h = res(h.shape[-1], "mid_res_1")(h, emb, train)
        for level, mult in reversed(list(enumerate(c.channel_mult))):
            for i in range(c.num_res_blocks + 1):
                h = res(mult * mc, f"up_{level}_res_{i}")(jnp.concatenate([h, skips.pop()], -1), emb, train)
                if ds in c.attention_resolutions:
                    h = attn(f"up_{level}_attn_{i}")(h, context)
                if level and i == c.num_res_blocks:
                    h = jnp.repeat(jnp.repeat(h, 2, axis=2), 2, axis=3)
                    h = Conv3d(h.shape[-1], dtype=dt, name=f"up_{level}_upsample")(h)
                    ds //= 2
        h = nn.silu(GroupNorm(c.norm_groups, dt)(h))
        return Conv3d(c.latent_channels, dtype=dt, name="conv_out")(h).astype(jnp.float32)


def init_params(model: IndomainUNet, key: jax.Array, batch: int = 1, text_len: int = 77) -> Any:
    """Parameters for ``model`` (their shapes do not depend on ``batch`` or ``text_len``)."""
    c = model.config
    x = jnp.zeros((batch, c.frames, c.latent_size, c.latent_size, c.latent_channels))
    return model.init(key, x, jnp.zeros((batch,), jnp.int32), x[:, 0], jnp.zeros((batch, text_len, c.text_dim)))["params"]


def param_count(params: Any) -> int:
    return int(sum(p.size for p in jax.tree.leaves(params)))


def net_fn(model: IndomainUNet, params: Any) -> Callable[[jax.Array, jax.Array, dict], jax.Array]:
    """``net_fn(x_t, t, cond)``: the network's raw output (ε or v, ``config.prediction``), as the loss
    trains it; ``cond = {"frame": (B, h, w, 4), "text": (B, L, D)}``."""

    def fn(x_t, t, cond):
        return model.apply({"params": params}, x_t, t, cond["frame"], cond["text"])

    return fn


def eps_fn(model: IndomainUNet, params: Any, schedule: NoiseSchedule) -> Callable[[jax.Array, jax.Array, dict], jax.Array]:
    """``eps_fn(x_t, t, cond) -> ε`` for the samplers and composition (a v-prediction converted with
    ``schedule``); ``cond`` as :func:`net_fn`."""
    net = net_fn(model, params)
    if model.config.prediction == "epsilon":
        return net
    return lambda x_t, t, cond: eps_from_velocity(schedule, x_t, net(x_t, t, cond).astype(jnp.float32), t)


def drop_text(cond: dict) -> dict:
    """The unconditional cond for classifier-free guidance: text embedding × 0, frame kept."""
    return {**cond, "text": jnp.zeros_like(cond["text"])}
