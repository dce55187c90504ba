"""Latent caches: video clips as VAE latents with their prompts' text embeddings, one ``.npz``:

* ``latents``: (N, 1 + F, h, w, 4) float16/float32, SD VAE latents already multiplied by the VAE
  scaling factor (0.18215); frame 0 is the conditioning frame, frames 1..F the future to predict;
* ``text_emb``: (N, L, D) float16/float32 text-encoder token embeddings;
* ``prompts``: (N,) strings;
* ``source`` (optional): a JSON string saying what the cache was encoded from (demos, codec,
  clip count), so a trainer can tell whether a cache it built still fits its config.

Also the linear latent -> RGB preview (:data:`LATENT_RGB`) and a synthetic cache of moving blobs.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import zipfile

import numpy as np

from a2a_jax.errors import UserError
from a2a_jax.run_folder import atomic_file

# Linear preview of SD latents as RGB (a least-squares fit of the VAE decoder's mean colour).
LATENT_RGB = np.array(
    [[0.298, 0.207, 0.208], [0.187, 0.286, 0.173], [-0.158, 0.189, 0.264], [-0.184, -0.271, -0.473]], np.float32
)


class LatentCacheError(UserError, ValueError):
    """A latent cache file is corrupt, lacks an array, or does not fit the model."""


@dataclasses.dataclass(frozen=True)
class LatentClips:
    """``latents`` (N, 1+F, h, w, 4) float32, ``text`` (N, L, D) float32, ``prompts`` N strings;
    ``source``: what it was encoded from ({} unknown)."""

    latents: np.ndarray
    text: np.ndarray
    prompts: tuple[str, ...]
    source: dict = dataclasses.field(default_factory=dict, compare=False)

    def __post_init__(self):
        if self.latents.ndim != 5 or self.text.ndim != 3 or not len(self.latents) == len(self.text) == len(self.prompts):
            raise LatentCacheError(
                f"latent cache needs latents (N, 1+F, h, w, C), text_emb (N, L, D) and N prompts; got "
                f"{self.latents.shape}, {self.text.shape}, {len(self.prompts)} prompts"
            )

    def check_model(self, cfg) -> None:
        """Refuses clips that do not fit an in-domain model config (frames, latent_size,
        latent_channels, text_dim, max_text_len)."""
        want = (1 + cfg.frames, cfg.latent_size, cfg.latent_size, cfg.latent_channels)
        if tuple(self.latents.shape[1:]) != want:
            raise LatentCacheError(f"latent cache clips are {self.latents.shape[1:]}, the model needs (1+F, h, w, C) "
                                   f"= {want}")
        if self.text.shape[2] != cfg.text_dim or self.text.shape[1] > cfg.max_text_len:
            raise LatentCacheError(f"latent cache text_emb is {self.text.shape}, the model needs "
                                   f"(N, L<={cfg.max_text_len}, {cfg.text_dim})")


def save_latent_cache(path: str | pathlib.Path, clips: LatentClips) -> None:
    """Writes ``clips`` to ``path`` atomically."""
    with atomic_file(path) as f:
        np.savez(f, latents=clips.latents, text_emb=clips.text, prompts=np.array(clips.prompts),
                 source=np.array(json.dumps(clips.source, sort_keys=True)))


def load_latent_cache(path: str | pathlib.Path) -> LatentClips:
    """The clips of the cache at ``path``; ``LatentCacheError`` names a corrupt or incomplete file."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no latent cache at {str(path)!r}" + (" (a folder: give a dataset's folder as "
                                                                        "data.path, or the .npz)" if path.is_dir() else ""))
    fix = "delete it (a trainer rebuilds it from the demos) or point at another cache"
    try:
        with np.load(path, allow_pickle=False) as f:
            missing = {"latents", "text_emb", "prompts"} - set(f.files)
            if missing:
                raise LatentCacheError(f"latent cache {path} lacks {sorted(missing)} (has {f.files}); {fix}")
            source = json.loads(str(f["source"])) if "source" in f.files else {}
            return LatentClips(f["latents"].astype(np.float32), f["text_emb"].astype(np.float32),
                               tuple(str(p) for p in f["prompts"]), source)
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as e:
        if isinstance(e, LatentCacheError):
            raise
        raise LatentCacheError(f"latent cache {path} is corrupt ({type(e).__name__}: {e}); {fix}") from None


SYNTHETIC_PROMPTS = ("a blob moving right", "a blob moving left", "a blob moving down", "a blob moving up")


def synthetic_clips(
    num_clips: int, frames: int, size: int, text_len: int, text_dim: int, *, channels: int = 4, seed: int = 0
) -> LatentClips:
    """Moving Gaussian blobs: the prompt (one of four) sets the direction, the first frame the start.

    Text embeddings are a fixed random (L, D) array per prompt; latents have roughly unit scale.
    """
    rng = np.random.default_rng(seed)
    directions = np.array([[0, 1], [0, -1], [1, 0], [-1, 0]], np.float32)
    prompt_emb = rng.standard_normal((len(SYNTHETIC_PROMPTS), text_len, text_dim)).astype(np.float32)
    colors = rng.uniform(-1.5, 1.5, (len(SYNTHETIC_PROMPTS), channels)).astype(np.float32)
    which = rng.integers(0, len(SYNTHETIC_PROMPTS), num_clips)
    start = rng.uniform(0.25 * size, 0.75 * size, (num_clips, 2)).astype(np.float32)
    speed = 0.6 * size / max(frames, 1) / 2
    yy, xx = np.mgrid[:size, :size].astype(np.float32)
    sigma = max(size / 8, 1.0)
    t = np.arange(1 + frames, dtype=np.float32)
    centers = start[:, None] + speed * t[None, :, None] * directions[which][:, None]  # (N, 1+F, 2)
    d2 = (yy - centers[..., 0, None, None]) ** 2 + (xx - centers[..., 1, None, None]) ** 2
    blob = np.exp(-d2 / (2 * sigma**2))[..., None]  # (N, 1+F, h, w, 1)
    latents = blob * colors[which][:, None, None, None] - 0.3
    return LatentClips(latents.astype(np.float32), prompt_emb[which], tuple(SYNTHETIC_PROMPTS[i] for i in which))
