"""Benchmark of ``a2a fvd``'s two costs: I3D feature extraction (videos/s) and video generation
(free-form and continued-denoising videos/s per method), with the projected time of the paper's
two FVD tables (6 methods x 2 sets x 1,000 videos, free-form and continued).

    python bench/bench_fvd.py --tiny      # CPU: tiny I3D (32 px, widths / 16), tiny AnimateDiff + in-domain
    python bench/bench_fvd.py             # GPU: published I3D (224 px, 400 logits) on 512 px videos;
                                          # AnimateDiff size (SD 1.5 + adapter v1-5-2 configs, random
                                          # weights, bf16) + the paper's in-domain UNet, 64^2 latents

I3D: uint8 videos at the source resolution go through the jitted preprocessing (resize of the
shorter side to 224, centre crop, [-1, 1]) and the network, batch by batch
(``a2a_jax.models.i3d.extract_features``). Generation: ``VideoGenerator`` as ``a2a fvd`` runs it:
SD-VAE encode of the real clip (first frame for free-form), ``--ddim`` (25) composed DDIM steps or
``--cd-steps`` (10) continued-denoising steps, VAE decode of the 8 generated frames. Methods
timed: ``indomain`` (JAX, whole sampler jitted) and ``ipa`` (AnimateDiff in torch on cond + uncond,
in-domain in JAX, eq. 3, Python-loop sampler). Vanilla / finetune / dreambooth cost as ipa minus the
in-domain pair; pa as ipa. Text embeddings are precomputed; no SparseCtrl ControlNet (it adds one
encoder pass per step).
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import a2a_jax  # noqa: E402
from a2a_jax import share_accelerator_with_torch  # noqa: E402

share_accelerator_with_torch()  # before JAX starts: torch shares the GPU

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from timing import seconds_per_call  # noqa: E402

from a2a_jax.composition import CompositionConfig  # noqa: E402
from a2a_jax.diffusion.sampling import SamplerConfig  # noqa: E402
from a2a_jax.eval.generate import ContinuedConfig, VideoGenerator  # noqa: E402
from a2a_jax.models.i3d import I3D, I3DConfig, feature_fn, init_i3d_params  # noqa: E402
from a2a_jax.planning.codec import animatediff_codec  # noqa: E402
from a2a_jax.planning.planner import PlanModel  # noqa: E402
from a2a_jax.tables import markdown_table  # noqa: E402
from bench.bench_animatediff import SD15_UNET, TINY_UNET, make_indomain  # noqa: E402
from bench.bench_planning import build_animatediff  # noqa: E402
from ports.animatediff import DTYPES, animatediff_score_model  # noqa: E402

TABLE_METHODS, TABLE_SETS, TABLE_VIDEOS = 6, 2, 1000
FEATURE_VIDEOS = (1 + TABLE_METHODS * 2) * TABLE_SETS * TABLE_VIDEOS  # real + generated, both kinds


def bench_i3d(cfg: I3DConfig, px: int, frames: int, batches, repeats: int, sync) -> list[list[str]]:
    model = I3D(cfg)
    fn = feature_fn(model, init_i3d_params(model, jax.random.key(0)))
    rows = []
    for b in batches:
        videos = jnp.asarray(np.random.default_rng(b).integers(0, 256, (b, frames, px, px, 3), dtype=np.uint8))
        sec = seconds_per_call(lambda: fn(videos), repeats, sync)
        rows.append(["I3D features", f"{frames} x {px}^2 -> {cfg.resolution}^2", str(b), f"{sec:.3f}",
                     f"{b / sec:.1f}", f"{FEATURE_VIDEOS * sec / b / 3600:.2f} h ({FEATURE_VIDEOS} videos)"])
        print(" | ".join(rows[-1]), flush=True)
    return rows


def generator(mode: str, ad, small, text_dim: int, batch: int, ddim: int, cd_steps: int, device) -> VideoGenerator:
    F = ad.cfg.num_frames
    embeds = torch.randn(2 * batch * F, 77, text_dim, device=device, dtype=ad.dtype)
    large = PlanModel(animatediff_score_model(ad), lambda latent, tasks: {"embeds": embeds}, leading_frames=1)
    text = jax.random.normal(jax.random.key(1), (batch, 77, small[1]))
    small_model = PlanModel(small[0], lambda latent, tasks: {"frame": latent, "text": text})
    return VideoGenerator(CompositionConfig(mode), small_model, large, animatediff_codec(ad),
                          SamplerConfig(num_steps=ddim, guidance=None), ContinuedConfig(700, cd_steps))


def bench_generation(ad, small, text_dim, px, frames, batches, ddim, cd_steps, repeats, sync, device):
    rows = []
    for mode in ("indomain", "ipa"):
        for b in batches:
            gen = generator(mode, ad, small, text_dim, b, ddim, cd_steps, device)
            clips = np.random.default_rng(b).integers(0, 256, (b, 1 + frames, px, px, 3), dtype=np.uint8)
            tasks = ["bench"] * b
            for kind, fn, steps in (("free-form", lambda: gen.free_form(clips[:, 0], tasks, jax.random.key(0)), ddim),
                                    ("continued", lambda: gen.continued(clips, tasks, jax.random.key(0))[0], cd_steps)):
                sec = seconds_per_call(fn, repeats, sync)
                videos = TABLE_METHODS * TABLE_SETS * TABLE_VIDEOS
                rows.append([f"{mode} {kind} ({steps} steps)", f"{1 + frames} x {px}^2", str(b), f"{sec:.3f}",
                             f"{b / sec:.2f}", f"{videos * sec / b / 3600:.2f} h ({videos} videos at this rate)"])
                print(" | ".join(rows[-1]), flush=True)
    return rows


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tiny", action="store_true", help="tiny models, CPU-sized (default: full size)")
    p.add_argument("--i3d-batches", default=None, help="I3D batch sizes (default 16,64; tiny 4)")
    p.add_argument("--gen-batches", default=None, help="generation batch sizes (default 8,16; tiny 2)")
    p.add_argument("--i3d-frames", type=int, default=16, help="frames per video for I3D (paper's continued denoising: 16)")
    p.add_argument("--ddim", type=int, default=25)
    p.add_argument("--cd-steps", type=int, default=10)
    p.add_argument("--dtype", default="bfloat16", help=f"AnimateDiff dtype, from {list(DTYPES)} (CPU: float32)")
    p.add_argument("--repeats", type=int, default=None)
    p.add_argument("--skip-generation", action="store_true")
    args = p.parse_args()
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.type == "cpu":
        torch.set_num_threads(1)
        args.dtype = "float32"
    sync = (lambda: torch.cuda.synchronize(device)) if device.type == "cuda" else (lambda: None)
    parse = lambda s, d: tuple(int(x) for x in (s or d).split(","))
    i3d_batches = parse(args.i3d_batches, "4" if args.tiny else "16,64")
    gen_batches = parse(args.gen_batches, "2" if args.tiny else "8,16")
    repeats = args.repeats or (2 if args.tiny else 3)
    i3d_cfg = I3DConfig(resolution=32, width_divisor=16) if args.tiny else I3DConfig()
    latent, frames = (8, 8) if args.tiny else (64, 8)
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
    print(f"device {device} ({name}), jax {jax.devices()[0].platform}; I3D {i3d_cfg}", flush=True)
    rows = [["what", "video", "batch", "s / batch", "videos/s", "projected table"]]
    ad = None
    if not args.skip_generation:
        ad = build_animatediff(args.tiny, latent, frames + 1, args.dtype, device)
    px_i3d = latent * ad.vae_scale_factor if ad is not None else (16 if args.tiny else 512)
    rows += bench_i3d(i3d_cfg, px_i3d, args.i3d_frames, i3d_batches, repeats, sync)
    if ad is not None:
        small = make_indomain(args.tiny, latent, frames)
        text_dim = (TINY_UNET if args.tiny else SD15_UNET)["cross_attention_dim"]
        print(f"AnimateDiff {sum(q.numel() for q in ad.unet.parameters()) / 1e6:.2f}M {args.dtype}, in-domain "
              f"{small[2] / 1e6:.2f}M; {px_i3d} px frames, {latent}^2 latents, 1 + {frames} frames", flush=True)
        rows += bench_generation(ad, small[:2], text_dim, px_i3d, frames, gen_batches, args.ddim, args.cd_steps,
                                 repeats, sync, device)
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
