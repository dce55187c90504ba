"""I3D (Inception-v1 inflated to 3D, Kinetics-400) in Flax: the feature network of FVD.

Architecture: Carreira & Zisserman, "Quo Vadis, Action Recognition?" (2017), as released by
DeepMind (kinetics-i3d, TF-Hub ``deepmind/i3d-kinetics-400/1``) and ported to torch by
pytorch-i3d (``rgb_imagenet.pt``) and by StyleGAN-V (``i3d_torchscript.pt``). Every unit is
conv3d (no bias) -> BatchNorm (eps 1e-3, inference statistics) -> ReLU with TF "SAME" padding;
max pools use "SAME" padding; the head is a VALID average pool (2, 7, 7) -> dropout (identity at
inference) -> 1x1x1 conv with bias -> mean over the remaining time steps.

FVD features (what this module returns): the **400 Kinetics logits averaged over time**, the
tensor ``RGB/inception_i3d/Mean:0`` the original TF-Hub FVD (google-research
``frechet_video_distance.py``) reads, and what StyleGAN-V's torchscript detector returns with
``return_features=True`` ("raw features before the softmax"). Not the 1024-d average-pool
features some repositories use.

Preprocessing (:func:`preprocess_videos`) matches StyleGAN-V as packaged in
``common_metrics_on_video_quality`` (``fvd/styleganv/fvd.py: preprocess_single``): bilinear
resize of the shorter side to 224 (half-pixel centres, no antialiasing = torch
``F.interpolate(mode="bilinear", align_corners=False)``), centre crop 224x224, then
``[0, 255] -> [-1, 1]``. For square frames this is the TF-Hub FVD's ``resize_bilinear`` to
224x224 followed by ``2x/255 - 1`` up to the resize kernel's pixel-centre convention (TF1's
``resize_bilinear`` uses corner-aligned sampling without half-pixel offsets).

Layout is channels-last: videos (B, T, H, W, 3). Tiny configs (``width_divisor``,
``resolution``) keep the topology and shrink every channel count, for tests on CPU.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from a2a_jax.config import setting

BN_EPS = 1e-3
MIN_FRAMES = 9  # three temporal stride-2 stages leave >= 2 steps for the (2, 7, 7) head pool

# The published layer sequence (pytorch-i3d / kinetics-i3d end-point names):
# ("conv", name, out_channels, kernel, stride) | ("pool", name, kernel, stride) |
# ("mixed", name, (b0, b1a, b1b, b2a, b2b, b3b) out_channels).
LAYERS: tuple[tuple, ...] = (
    ("conv", "Conv3d_1a_7x7", 64, (7, 7, 7), (2, 2, 2)),
    ("pool", "MaxPool3d_2a_3x3", (1, 3, 3), (1, 2, 2)),
    ("conv", "Conv3d_2b_1x1", 64, (1, 1, 1), (1, 1, 1)),
    ("conv", "Conv3d_2c_3x3", 192, (3, 3, 3), (1, 1, 1)),
    ("pool", "MaxPool3d_3a_3x3", (1, 3, 3), (1, 2, 2)),
    ("mixed", "Mixed_3b", (64, 96, 128, 16, 32, 32)),
    ("mixed", "Mixed_3c", (128, 128, 192, 32, 96, 64)),
    ("pool", "MaxPool3d_4a_3x3", (3, 3, 3), (2, 2, 2)),
    ("mixed", "Mixed_4b", (192, 96, 208, 16, 48, 64)),
    ("mixed", "Mixed_4c", (160, 112, 224, 24, 64, 64)),
    ("mixed", "Mixed_4d", (128, 128, 256, 24, 64, 64)),
    ("mixed", "Mixed_4e", (112, 144, 288, 32, 64, 64)),
    ("mixed", "Mixed_4f", (256, 160, 320, 32, 128, 128)),
    ("pool", "MaxPool3d_5a_2x2", (2, 2, 2), (2, 2, 2)),
    ("mixed", "Mixed_5b", (256, 160, 320, 32, 128, 128)),
    ("mixed", "Mixed_5c", (384, 192, 384, 48, 128, 128)),
)
# Inception branch units: (name, kernel, index into the module's channel tuple).
MIXED_UNITS = (("b0", 1, 0), ("b1a", 1, 1), ("b1b", 3, 2), ("b2a", 1, 3), ("b2b", 3, 4), ("b3b", 1, 5))


@dataclasses.dataclass(frozen=True)
class I3DConfig:
    """``width_divisor`` 1 and ``resolution`` 224 are the published network; larger divisors
    shrink every channel count (``max(1, c // width_divisor)``) for tests."""

    num_classes: int = setting(400, min=1)  # logits of the classifier head
    resolution: int = setting(224, min=1)  # input frame size (px)
    width_divisor: int = setting(1, min=1)  # channel widths divided by this (tiny test models)

    def width(self, channels: int) -> int:
        return max(1, channels // self.width_divisor)

    @property
    def head_pool(self) -> tuple[int, int, int]:
        """The head's VALID average-pool window: (2, 7, 7) at 224 px (five spatial stride-2 stages)."""
        side = math.ceil(self.resolution / 32)
        return (2, side, side)


def unit_channels(cfg: I3DConfig) -> dict[str, tuple[int, int, tuple[int, int, int]]]:
    """Every conv unit of the network: ``path -> (in_channels, out_channels, kernel)``, in order;
    ``path`` is the pytorch-i3d module path (``Conv3d_1a_7x7``, ``Mixed_3b.b1b``, ``logits``)."""
    units, c = {}, 3
    for layer in LAYERS:
        if layer[0] == "conv":
            _, name, out, kernel, _ = layer
            units[name] = (c, cfg.width(out), kernel)
            c = cfg.width(out)
        elif layer[0] == "mixed":
            _, name, outs = layer
            outs = tuple(cfg.width(o) for o in outs)
            for unit, k, i in MIXED_UNITS:
                cin = outs[i - 1] if unit in ("b1b", "b2b") else c
                units[f"{name}.{unit}"] = (cin, outs[i], (k, k, k))
            c = outs[0] + outs[2] + outs[4] + outs[5]
    units["logits"] = (c, cfg.num_classes, (1, 1, 1))
    return units


class FrozenBatchNorm(nn.Module):
    """Inference BatchNorm with stored statistics: ``(x - mean) / sqrt(var + eps) * scale + bias``."""

    @nn.compact
    def __call__(self, x):
        c = x.shape[-1]
        scale = self.param("scale", nn.initializers.ones, (c,))
        bias = self.param("bias", nn.initializers.zeros, (c,))
        mean = self.param("mean", nn.initializers.zeros, (c,))
        var = self.param("var", nn.initializers.ones, (c,))
        return (x - mean) * (scale * jax.lax.rsqrt(var + BN_EPS)) + bias


class Unit3D(nn.Module):
    """conv3d (TF "SAME", no bias) -> FrozenBatchNorm -> ReLU. (B, T, H, W, C) -> (B, T', H', W', out)."""

    features: int
    kernel: tuple[int, int, int]
    stride: tuple[int, int, int] = (1, 1, 1)

    @nn.compact
    def __call__(self, x):
        x = nn.Conv(self.features, self.kernel, self.stride, padding="SAME", use_bias=False,
                    kernel_init=nn.initializers.he_normal(), name="conv3d")(x)
        return nn.relu(FrozenBatchNorm(name="bn")(x))


def max_pool_same(x: jax.Array, kernel, stride) -> jax.Array:
    """TF "SAME" max pooling (padding never wins: inputs are ReLU outputs, pytorch-i3d pads with 0)."""
    return nn.max_pool(x, tuple(kernel), tuple(stride), padding="SAME")


class InceptionModule(nn.Module):
    channels: tuple[int, int, int, int, int, int]

    @nn.compact
    def __call__(self, x):
        u = {name: Unit3D(self.channels[i], (k,) * 3, name=name) for name, k, i in MIXED_UNITS}
        b0 = u["b0"](x)
        b1 = u["b1b"](u["b1a"](x))
        b2 = u["b2b"](u["b2a"](x))
        b3 = u["b3b"](max_pool_same(x, (3, 3, 3), (1, 1, 1)))
        return jnp.concatenate([b0, b1, b2, b3], axis=-1)


class I3D(nn.Module):
    """Videos (B, T, r, r, 3) in [-1, 1], T >= 9 -> time-averaged logits (B, num_classes) float32."""

    config: I3DConfig = I3DConfig()

    @nn.compact
    def __call__(self, x):
        c = self.config
        if x.ndim != 5 or x.shape[-1] != 3 or x.shape[2:4] != (c.resolution, c.resolution):
            raise ValueError(f"I3D input must be (B, T, {c.resolution}, {c.resolution}, 3), got {tuple(x.shape)}")
        if x.shape[1] < MIN_FRAMES:
            raise ValueError(f"I3D needs at least {MIN_FRAMES} frames per video, got {x.shape[1]}")
        x = x.astype(jnp.float32)
        for layer in LAYERS:
            if layer[0] == "conv":
                _, name, out, kernel, stride = layer
                x = Unit3D(c.width(out), kernel, stride, name=name)(x)
            elif layer[0] == "pool":
                x = max_pool_same(x, layer[2], layer[3])
            else:
                x = InceptionModule(tuple(c.width(o) for o in layer[2]), name=layer[1])(x)
        x = nn.avg_pool(x, c.head_pool, (1, 1, 1), padding="VALID")
        x = nn.Conv(c.num_classes, (1, 1, 1), use_bias=True, name="logits")(x)  # (B, T'', 1, 1, classes)
        return x.mean(axis=(1, 2, 3))


def init_i3d_params(model: I3D, key: jax.Array) -> Any:
    """Random parameters (shapes are what matter: real ones come from ``ports.i3d.load_i3d``),
    drawn on the host from the shapes alone (``jax.eval_shape``), seeded by ``key``: conv kernels
    He-normal (std sqrt(2 / fan_in)), biases zero, FrozenBatchNorm the identity. ``model.init``
    runs a forward pass, which compiles for 1-2 min on a CPU, eager or jitted, and so would ~100
    separate JAX draws."""
    r = model.config.resolution
    shapes = jax.eval_shape(lambda k: model.init(k, jnp.zeros((1, MIN_FRAMES, r, r, 3)))["params"], key)
    rng = np.random.default_rng(np.asarray(jax.random.key_data(key)).ravel().tolist())

    def draw(path, leaf):
        if path[-1].key == "kernel":
            value = rng.standard_normal(leaf.shape) * math.sqrt(2.0 / math.prod(leaf.shape[:-1]))
        else:
            value = np.full(leaf.shape, 1.0 if path[-1].key in ("scale", "var") else 0.0)
        return jnp.asarray(value, leaf.dtype)

    return jax.tree_util.tree_map_with_path(draw, shapes)


# ------------------------------------------------------------------------------ preprocessing


def resize_bilinear(frames: jax.Array, size: tuple[int, int]) -> jax.Array:
    """(N, H, W, C) -> (N, *size, C): bilinear, half-pixel centres, no antialiasing (torch's
    ``F.interpolate(mode="bilinear", align_corners=False)``, which FVD code uses)."""
    n, h, w, ch = frames.shape
    scale = jnp.array([size[0] / h, size[1] / w], jnp.float32)
    return jax.image.scale_and_translate(
        frames.astype(jnp.float32), (n, size[0], size[1], ch), (1, 2), scale, jnp.zeros(2, jnp.float32),
        method="linear", antialias=False,
    )


def preprocess_videos(videos: jax.Array, resolution: int = 224) -> jax.Array:
    """uint8 / [0, 255] videos (B, T, H, W, 3) -> (B, T, r, r, 3) float32 in [-1, 1]: shorter side
    resized to ``r`` (the longer to ``ceil(L * r / short)``), centre crop (StyleGAN-V's FVD)."""
    if videos.ndim != 5 or videos.shape[-1] != 3:
        raise ValueError(f"videos must be (B, T, H, W, 3) RGB, got {tuple(videos.shape)}")
    B, T, H, W, _ = videos.shape
    scale = resolution / min(H, W)
    size = (resolution, math.ceil(W * scale)) if H < W else (math.ceil(H * scale), resolution)
    frames = videos.reshape(B * T, H, W, 3)
    if (H, W) != size:
        frames = resize_bilinear(frames, size)
    top, left = (size[0] - resolution) // 2, (size[1] - resolution) // 2
    frames = frames[:, top:top + resolution, left:left + resolution].astype(jnp.float32)
    return (frames / 255.0 - 0.5).reshape(B, T, resolution, resolution, 3) * 2.0


def feature_fn(model: I3D, params: Any) -> Callable[[jax.Array], jax.Array]:
    """Jitted ``videos uint8 (B, T, H, W, 3) -> FVD features (B, num_classes) float32``."""

    @jax.jit
    def fn(videos):
        return model.apply({"params": params}, preprocess_videos(videos, model.config.resolution))

    return fn


def extract_features(features: Callable[[jax.Array], jax.Array], videos: np.ndarray, batch_size: int = 16,
                     progress: Callable[[int, int], None] | None = None) -> np.ndarray:
    """FVD features (N, D) float64 of ``videos`` (N, T, H, W, 3) uint8, ``batch_size`` at a time (the
    last batch padded by repeating its final video, so one program serves every batch)."""
    videos = np.asarray(videos)
    if videos.ndim != 5 or len(videos) == 0:
        raise ValueError(f"videos must be a non-empty (N, T, H, W, 3) array, got {videos.shape}")
    out = []
    for start in range(0, len(videos), batch_size):
        chunk = videos[start:start + batch_size]
        n = len(chunk)
        if n < batch_size:
            chunk = np.concatenate([chunk, np.repeat(chunk[-1:], batch_size - n, axis=0)])
        out.append(np.asarray(features(jnp.asarray(chunk)), np.float64)[:n])
        if progress is not None:
            progress(start + n, len(videos))
    return np.concatenate(out)
