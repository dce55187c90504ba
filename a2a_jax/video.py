"""Videos: uint8 frames written to GIF or MP4 (imageio), and their pixel error against real frames."""

from __future__ import annotations

import pathlib

import numpy as np

from a2a_jax.errors import UserError


def write_video(path: str | pathlib.Path, frames: np.ndarray, fps: int) -> None:
    """frames (T, H, W, 3) uint8 -> ``path`` (.gif or .mp4)."""

    out = pathlib.Path(path)
    if out.suffix not in (".gif", ".mp4"):
        raise UserError(f"video path must end in .gif or .mp4, got {str(path)!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix == ".gif":  # PIL's fast octree palette per frame: ~0.7 ms a frame, its median cut ~50
        from PIL import Image

        images = [Image.fromarray(f).quantize(method=Image.Quantize.FASTOCTREE) for f in np.asarray(frames)]
        images[0].save(out, save_all=True, append_images=images[1:], duration=1000 / fps, loop=0)
    else:
        import imageio

        imageio.mimsave(out, list(frames), fps=fps)


def pixel_mse(video: np.ndarray, real: np.ndarray) -> float:
    """Mean squared error (0-1 scale) of uint8 frames 1.. of ``video`` against ``real`` (B, 1 + P, H, W, 3)."""
    err = (video[:, 1:].astype(np.float32) - real[:, 1:].astype(np.float32)) / 255.0
    return float(np.mean(err ** 2))
