"""Inverse dynamics: ``a_t = f(embed(frame_t), embed(frame_t+1))`` (paper appendix; UniPi).

Both frames go through the same frame encoder, the two embeddings are concatenated
(paper: 2 x 768 = 1,536) and an MLP head maps them to the 4-dim MetaWorld action
(``fusion: late``, the official design). With the conv encoder, ``fusion: early`` instead
stacks the pair as channels (frame, next frame, their difference: 9 channels) before the first
conv, so a displacement of a pixel or two reaches the convs directly rather than through two
separate embeddings; the head then maps that one embedding.

Frame encoders (``IDMConfig.encoder``):

* ``"conv"`` (default, no weights needed): a small strided conv net, trained jointly with the head;
* ``"vc1"``: VC-1 base (a MAE ViT-B/16, 768-dim CLS embedding) loaded from a local checkpoint
  folder through :mod:`ports.vc1` and kept frozen (the official setup: frozen VC-1 + one linear
  layer, i.e. ``hidden: []``).

Frames enter as uint8 ``(B, H, W, 3)`` at any resolution; each encoder resizes them itself.

    model = InverseDynamics(IDMConfig())
    params = init_idm(model, jax.random.key(0))
    action = model.apply({"params": params}, frame, next_frame)   # (B, 4)
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from a2a_jax.config import setting
from a2a_jax.errors import MissingFileError
from a2a_jax.models.indomain_unet import attend

ENCODERS = ("conv", "vc1")
FUSIONS = ("late", "early")
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclasses.dataclass(frozen=True)
class ConvEncoderConfig:
    image_size: int = setting(64, min=1)  # frames are resized to image_size x image_size first
    channels: tuple[int, ...] = setting((32, 64, 128, 128), min=1)  # one stride-2 3x3 conv each
    embed_dim: int = setting(768, min=1)  # frame embedding width


@dataclasses.dataclass(frozen=True)
class ViTConfig:
    """A ViT as in timm / MAE (pre-norm blocks, LayerNorm eps 1e-6, exact GELU); the CLS token
    after the final norm is the embedding. Defaults: ViT-B/16 at 224 px (VC-1 base)."""

    image_size: int = setting(224, min=1)  # input size (px)
    patch: int = setting(16, min=1)  # patch size (px)
    width: int = setting(768, min=1)  # token width
    depth: int = setting(12, min=1)  # transformer blocks
    heads: int = setting(12, min=1)  # attention heads
    mlp_ratio: float = setting(4.0, min=0)  # MLP width / token width


@dataclasses.dataclass(frozen=True)
class IDMConfig:
    encoder: str = setting("conv", choices=ENCODERS)  # "conv" (trained jointly) | "vc1" (frozen, from vc1_path)
    fusion: str = setting("late", choices=FUSIONS)  # "late": embed each frame, concat (official) | "early": conv only, pair as channels
    conv: ConvEncoderConfig = ConvEncoderConfig()
    vit: ViTConfig = ViTConfig()
    vc1_path: str = ""  # local folder with VC-1's checkpoint (ports.vc1.CHECKPOINT_FILE)
    hidden: tuple[int, ...] = setting((512,), min=1)  # MLP head widths; [] = one linear layer (official)
    action_dim: int = setting(4, min=1)  # action size (MetaWorld: 4)

    def __post_init__(self):
        if self.encoder not in ENCODERS:
            raise ValueError(f"IDM encoder must be one of {ENCODERS}, got {self.encoder!r}")
        if self.fusion not in FUSIONS or (self.fusion == "early" and self.encoder != "conv"):
            raise ValueError(f"IDM fusion must be one of {FUSIONS} ('early' with encoder 'conv' only), got "
                             f"fusion={self.fusion!r} with encoder={self.encoder!r}")

    @property
    def embed_dim(self) -> int:
        return self.conv.embed_dim if self.encoder == "conv" else self.vit.width

    @property
    def frozen_encoder(self) -> bool:
        return self.encoder == "vc1"


def resize_frames(frames: jax.Array, size: int) -> jax.Array:
    """uint8 or float (B, H, W, 3) -> float32 (B, size, size, 3) in [0, 1] (bilinear)."""
    x = frames.astype(jnp.float32)
    if frames.dtype == jnp.uint8:
        x = x / 255.0
    if x.shape[1:3] != (size, size):
        x = jax.image.resize(x, (x.shape[0], size, size, 3), "bilinear", antialias=True)
    return x


class ConvEncoder(nn.Module):
    """uint8 (B, H, W, 3) -> (B, embed_dim): strided convs (SiLU), flatten, linear. Given
    ``next_frames`` too (early fusion), the input is the pair and its difference, (B, H, W, 9)."""

    config: ConvEncoderConfig

    @nn.compact
    def __call__(self, frames, next_frames=None):
        c = self.config
        x = resize_frames(frames, c.image_size) * 2.0 - 1.0
        if next_frames is not None:
            x1 = resize_frames(next_frames, c.image_size) * 2.0 - 1.0
            x = jnp.concatenate([x, x1, x1 - x], axis=-1)
        for i, ch in enumerate(c.channels):
            x = nn.silu(nn.Conv(ch, (3, 3), strides=2, padding=1, name=f"conv_{i}")(x))
        return nn.Dense(c.embed_dim, name="proj")(x.reshape(x.shape[0], -1))


class ViTBlock(nn.Module):
    width: int
    heads: int
    mlp_ratio: float

    @nn.compact
    def __call__(self, x):
        B, N, D = x.shape
        h = nn.LayerNorm(epsilon=1e-6, name="norm1")(x)
        qkv = nn.Dense(3 * D, name="qkv")(h).reshape(B, N, 3, self.heads, D // self.heads)
        x = x + nn.Dense(D, name="proj")(attend(qkv[:, :, 0], qkv[:, :, 1], qkv[:, :, 2]).reshape(B, N, D))
        h = nn.LayerNorm(epsilon=1e-6, name="norm2")(x)
        h = nn.Dense(D, name="fc2")(nn.gelu(nn.Dense(int(D * self.mlp_ratio), name="fc1")(h), approximate=False))
        return x + h


class ViTEncoder(nn.Module):
    """uint8 (B, H, W, 3) -> (B, width): resize to image_size, ImageNet normalisation (VC-1's
    transform), patchify, CLS + learned positions, blocks, final LayerNorm, CLS token."""

    config: ViTConfig

    @nn.compact
    def __call__(self, frames):
        c = self.config
        x = (resize_frames(frames, c.image_size) - jnp.array(IMAGENET_MEAN)) / jnp.array(IMAGENET_STD)
        x = nn.Conv(c.width, (c.patch, c.patch), strides=c.patch, padding="VALID", name="patch_embed")(x)
        x = x.reshape(x.shape[0], -1, c.width)
        cls = self.param("cls_token", nn.initializers.normal(0.02), (1, 1, c.width))
        x = jnp.concatenate([jnp.broadcast_to(cls, (x.shape[0], 1, c.width)), x], axis=1)
        x = x + self.param("pos_embed", nn.initializers.normal(0.02), (1, x.shape[1], c.width))
        for i in range(c.depth):
            x = ViTBlock(c.width, c.heads, c.mlp_ratio, name=f"block_{i}")(x)
        return nn.LayerNorm(epsilon=1e-6, name="norm")(x)[:, 0]


def make_encoder(cfg: IDMConfig) -> nn.Module:
    return ConvEncoder(cfg.conv) if cfg.encoder == "conv" else ViTEncoder(cfg.vit)


class IDMHead(nn.Module):
    """(B, 2·embed_dim) (late fusion) or (B, embed_dim) (early) -> (B, action_dim): Dense + ReLU per hidden width, then linear."""

    hidden: tuple[int, ...]
    action_dim: int

    @nn.compact
    def __call__(self, h):
        for i, width in enumerate(self.hidden):
            h = nn.relu(nn.Dense(width, name=f"hidden_{i}")(h))
        return nn.Dense(self.action_dim, name="out")(h)


class InverseDynamics(nn.Module):
    """``(frame, next_frame)`` uint8 (B, H, W, 3) each -> action (B, action_dim).

    Params: ``{"encoder": ..., "head": ...}``; :meth:`head_only` applies the head to
    precomputed embeddings (B, 2·embed_dim), for frozen encoders (late fusion)."""

    config: IDMConfig

    def setup(self):
        self.encoder = make_encoder(self.config)
        self.head = IDMHead(self.config.hidden, self.config.action_dim)

    def embed(self, frames):
        return self.encoder(frames)

    def __call__(self, frame, next_frame):
        if frame.shape != next_frame.shape or frame.ndim != 4 or frame.shape[-1] != 3:
            raise ValueError(f"frame and next_frame must both be (B, H, W, 3), got {frame.shape} and {next_frame.shape}")
        if self.config.fusion == "early":
            return self.head(self.encoder(frame, next_frame))
        e = self.encoder(jnp.concatenate([frame, next_frame]))
        e0, e1 = jnp.split(e, 2)
        return self.head(jnp.concatenate([e0, e1], axis=-1))

    def head_only(self, pair_embeddings):
        return self.head(pair_embeddings)


def init_idm(model: InverseDynamics, key: jax.Array, frame_hw: tuple[int, int] = (64, 64)) -> Any:
    """Random parameters ``{"encoder", "head"}`` (their shapes do not depend on ``frame_hw``)."""
    x = jnp.zeros((1, *frame_hw, 3), jnp.uint8)
    return model.init(key, x, x)["params"]


def load_frozen_encoder(cfg: IDMConfig) -> Any:
    """The frozen encoder's parameters (VC-1 from ``cfg.vc1_path`` through ports.vc1)."""
    if cfg.encoder != "vc1":
        raise ValueError(f"encoder {cfg.encoder!r} is trained jointly; it has no frozen checkpoint")
    if not cfg.vc1_path or not pathlib.Path(cfg.vc1_path).is_dir():
        raise MissingFileError(f"IDM encoder 'vc1' needs vc1_path= a local folder with the VC-1 base checkpoint; "
                                f"got {cfg.vc1_path!r}, which is not a folder (no weights can be downloaded here)")
    from ports.vc1 import load_vc1

    params = load_vc1(cfg.vc1_path, cfg.vit.depth)
    check_vit_shapes(params, cfg.vit, cfg.vc1_path)
    return jax.tree.map(np.asarray, params)


def check_vit_shapes(params: Any, vit_config, source: str) -> None:
    """Refuses ``params`` whose shapes do not fit ``ViTEncoder(vit_config)``, naming the first mismatch."""
    c = vit_config
    want = jax.eval_shape(lambda k: ViTEncoder(c).init(k, np.zeros((1, c.image_size, c.image_size, 3), np.uint8)),
                          jax.random.key(0))["params"]
    for path, leaf in jax.tree_util.tree_leaves_with_path(want):
        got = params
        for k in path:
            got = got[k.key]
        if tuple(got.shape) != tuple(leaf.shape):
            name = "/".join(k.key for k in path)
            raise ValueError(f"VC-1 checkpoint in {str(source)!r}: {name} has shape {got.shape}, the ViT config "
                             f"{vit_config} needs {leaf.shape}")
