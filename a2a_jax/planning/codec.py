"""Frames <-> latents and prompts -> text embeddings for planning, and latent caches from demos.

A :class:`FrameCodec` maps uint8 frames (B, F, H, W, 3) to channels-last SD-style latents
(B, F, H/8, W/8, 4) (already scaled by the VAE scaling factor) and back. Two codecs:

* ``"animatediff"``: the SD VAE of an AnimateDiff folder, through ``ports.animatediff``
  (``encode_frames`` / ``decode_latents``);
* ``"standin"``: a deterministic JAX stand-in with no weights: 8x8 average pooling, then the
  least-squares inverse of the linear latent->RGB preview (``a2a_jax.data.latents.LATENT_RGB``);
  decoding applies the preview and upsamples bilinearly. ``decode(encode(x))`` is ``x`` blurred
  to 1/8 resolution. For tests and CPU smoke runs only: it is no VAE.

Text: the official in-domain model reads CLIP ViT-B/32 token embeddings (512-d, 77 tokens).
:func:`text_embedder` picks the in-domain text encoder from the run config's ``data.text_encoder``:
a CLIP text folder (``ports.clip_text``), or ``""`` for the stand-in :func:`standin_text`, which
gives each prompt a fixed random (L, D) array (seeded by its CRC32), the same one at training and
planning time.
"""

from __future__ import annotations

import dataclasses
import functools
import zlib
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

CODECS = ("standin", "animatediff", "prior")  # prior: the stand-in prior's (a2a_jax.train.prior.prior_codec)


@dataclasses.dataclass(frozen=True, eq=False)
class FrameCodec:
    """``encode(uint8 (B, F, H, W, 3)) -> (B, F, H/factor, W/factor, 4)``; ``decode`` the inverse."""

    name: str
    encode: Callable[[jax.Array], jax.Array]
    decode: Callable[[jax.Array], jax.Array]
    factor: int = 8


def _check_frames(frames) -> None:
    if frames.ndim != 5 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"frames must be uint8 (B, F, H, W, 3), got {frames.dtype} {tuple(frames.shape)}")


@functools.cache
def standin_codec(factor: int = 8) -> FrameCodec:
    """The weight-free JAX stand-in codec (see the module docstring)."""
    from a2a_jax.data.latents import LATENT_RGB

    to_rgb = jnp.asarray(LATENT_RGB)  # (4, 3)
    to_latent = jnp.asarray(np.linalg.pinv(LATENT_RGB))  # (3, 4)

    @jax.jit
    def encode(frames):
        B, F, H, W, _ = frames.shape
        x = frames.astype(jnp.float32) / 127.5 - 1.0
        x = x.reshape(B, F, H // factor, factor, W // factor, factor, 3).mean((3, 5))
        return x @ to_latent

    @jax.jit
    def decode(latents):
        B, F, h, w, _ = latents.shape
        rgb = jax.image.resize(latents @ to_rgb, (B, F, h * factor, w * factor, 3), "linear")
        return jnp.clip(jnp.round((rgb + 1.0) * 127.5), 0, 255).astype(jnp.uint8)

    def checked_encode(frames):
        _check_frames(frames)
        if frames.shape[2] % factor or frames.shape[3] % factor:
            raise ValueError(f"frame size {frames.shape[2:4]} is not a multiple of the codec factor {factor}")
        return encode(frames)

    return FrameCodec("standin", checked_encode, decode, factor)


def animatediff_codec(ad) -> FrameCodec:
    """The SD VAE of a loaded ``ports.animatediff.AnimateDiff`` (factor ``ad.vae_scale_factor``)."""
    from ports.animatediff import decode_latents, encode_frames

    return FrameCodec("animatediff", lambda frames: encode_frames(ad, frames), lambda z: decode_latents(ad, z),
                      ad.vae_scale_factor)


def sharded_codec(replicas: Sequence[FrameCodec], mesh) -> FrameCodec:
    """A codec made of one replica per local device of ``mesh`` (a torch VAE per device): frames
    or latents are split over the mesh and device i's rows go through ``replicas[i]``."""
    from a2a_jax.parallel import map_shards

    first = replicas[0]
    per = lambda fn_name: lambda x: map_shards(lambda i, piece: getattr(replicas[i], fn_name)(piece), mesh, x)
    return FrameCodec(first.name, per("encode"), per("decode"), first.factor)


def standin_text(prompts: Sequence[str], length: int, dim: int) -> np.ndarray:
    """float32 (B, length, dim): a fixed unit-normal array per prompt (seeded by its CRC32)."""
    return np.stack([np.random.default_rng(zlib.crc32(p.encode())).standard_normal((length, dim)).astype(np.float32)
                     for p in prompts])


def text_embedder(text_encoder: str, length: int, dim: int) -> Callable[[Sequence[str]], np.ndarray]:
    """``prompts -> float32 (B, L, D)``: ``text_encoder=""`` the stand-in (L = ``length``, D = ``dim``);
    otherwise a local CLIP text folder (``ports.clip_text``: L = 77, D = its width; ``length``/``dim`` unused)."""
    if not text_encoder:
        return functools.partial(standin_text, length=length, dim=dim)
    from ports.clip_text import clip_text_fn

    return clip_text_fn(text_encoder)


def latent_cache_from_demos(demos_path: str, codec: FrameCodec, *, frames: int, clips: int, text_len: int,
                            text_dim: int, tasks: Sequence[str] | None = None, seed: int = 0,
                            batch: int = 16, success_only: bool = True, prompt_key: str = "in_domain",
                            text_encoder: str = "", text_fn: Callable[[list[str]], np.ndarray] | None = None):
    """A :class:`a2a_jax.data.latents.LatentClips` of ``clips`` clips (1 + ``frames`` frames,
    spread evenly from a random start to the episode's end, as AVDC) of the demos at
    ``demos_path``, encoded with ``codec``, with the :func:`text_embedder` of ``text_encoder`` of the
    in-domain prompts. ``prompt_key="animatediff"`` takes the AnimateDiff prompts instead, and
    ``text_fn(prompts) -> (B, L, D)`` another text encoder (then text_len / text_dim / text_encoder are unused)."""
    from a2a_jax.data.latents import LatentClips
    from a2a_jax.data.loaders import Demos, video_clips

    eps = Demos(demos_path).episodes(tasks, success_only=success_only)
    stream = video_clips(eps, batch, seed=seed, n_frames=1 + frames)
    latents, prompts = [], []
    while sum(len(x) for x in latents) < clips:
        b = next(stream)
        latents.append(np.asarray(codec.encode(jnp.asarray(b["video"]))))
        prompts += [str(p) for p in b[prompt_key]]
    latents = np.concatenate(latents)[:clips]
    prompts = prompts[:clips]
    text_fn = text_embedder(text_encoder, text_len, text_dim) if text_fn is None else text_fn
    text = np.asarray(text_fn(prompts), np.float32)
    return LatentClips(latents.astype(np.float32), text, tuple(prompts))
