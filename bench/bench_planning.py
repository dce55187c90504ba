"""Benchmark of closed-loop visual planning: plans/s of the batched planner (all envs of a task
in one composed sampler call) vs one env at a time (the official loop), in the same run, and the
projected wall time of the paper's full planning table.

    python bench/bench_planning.py --tiny            # CPU: tiny AnimateDiff + tiny in-domain, 16^2 latents
    python bench/bench_planning.py                   # GPU: AnimateDiff size (SD 1.5 + adapter v1-5-2 configs,
                                                     # random weights), 64^2 latents (512 px), batch 1 vs 15

One plan = what the planner does per env step (``VideoPlanner.plan``): SD-VAE encode of the
current frame, ``--ddim`` composed IPA steps (AnimateDiff 9 frames on cond + uncond in one call,
in-domain 8 frames likewise, eq. 3), VAE decode of the 8 planned frames. Text embeddings are
precomputed (they do not change within a rollout); no SparseCtrl ControlNet (it adds one
encoder pass per step). Env stepping and rendering are not included (MJX + GPU rendering are
orders of magnitude cheaper per step; see bench/env_step.py).

Projection: the table is 9 tasks x 5 seeds x 3 rollouts = 135 rollouts of at most ``--max-steps``
(200) env steps, one plan per step. Batched: 9 x 200 batched plans of 15 envs (every rollout of
a task together); one at a time: 135 x 200 single plans. Upper bounds (successful rollouts stop early).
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
import numpy as np  # noqa: E402
import torch  # noqa: E402
from timing import seconds_per_call  # noqa: E402

from a2a_jax.composition import CompositionConfig  # noqa: E402
from a2a_jax.diffusion import make_schedule  # noqa: E402
from a2a_jax.diffusion.sampling import SamplerConfig  # noqa: E402
from a2a_jax.planning.codec import animatediff_codec  # noqa: E402
from a2a_jax.planning.planner import PlanModel, VideoPlanner  # noqa: E402
from a2a_jax.tables import markdown_table  # noqa: E402
from bench.bench_animatediff import SD15_UNET, TINY_UNET, build_unet, make_indomain  # noqa: E402
from ports.animatediff import DTYPES, AnimateDiff, AnimateDiffConfig, animatediff_score_model  # noqa: E402

SD_VAE = dict(block_out_channels=(128, 256, 512, 512), down_block_types=("DownEncoderBlock2D",) * 4,
              up_block_types=("UpDecoderBlock2D",) * 4, layers_per_block=2, latent_channels=4, norm_num_groups=32)
TINY_VAE = dict(block_out_channels=(32, 64), down_block_types=("DownEncoderBlock2D",) * 2,
                up_block_types=("UpDecoderBlock2D",) * 2, latent_channels=4, norm_num_groups=32)
TABLE_TASKS, TABLE_SEEDS, TABLE_ROLLOUTS = 9, 5, 3


def build_animatediff(tiny: bool, latent: int, frames: int, dtype_name: str, device: torch.device) -> AnimateDiff:
    from diffusers import AutoencoderKL

    torch.manual_seed(0)
    with device:
        vae = AutoencoderKL(**(TINY_VAE if tiny else SD_VAE)).eval().requires_grad_(False)
    dtype = DTYPES[dtype_name]
    unet = build_unet(tiny, device).to(dtype)
    return AnimateDiff(cfg=AnimateDiffConfig(num_frames=frames, latent_size=latent, dtype=dtype_name), tokenizer=None,
                       text_encoder=None, vae=vae.to(dtype), unet=unet, scheduler=None, controlnet=None, pipeline=None,
                       schedule=make_schedule(), device=device, dtype=dtype)


def planner_for(n_envs: int, ad: AnimateDiff, small, text_dim: int, ddim: int, device) -> VideoPlanner:
    F = ad.cfg.num_frames
    embeds = torch.randn(2 * n_envs * F, 77, text_dim, device=device, dtype=ad.dtype)
    large = PlanModel(animatediff_score_model(ad), lambda latent, tasks: {"embeds": embeds}, leading_frames=1)
    text = jax.random.normal(jax.random.key(1), (n_envs, 77, small[1]))
    small_model = PlanModel(small[0], lambda latent, tasks: {"frame": latent, "text": text})
    return VideoPlanner(CompositionConfig("ipa"), small_model, large, animatediff_codec(ad),
                        SamplerConfig(num_steps=ddim, guidance=None), ["bench"] * n_envs)


def time_plans(planner: VideoPlanner, n_envs: int, px: int, repeats: int, sync) -> float:
    """Seconds per ``plan`` call (after one warm-up call, whose plan's shape is checked)."""
    frames = np.random.default_rng(0).integers(0, 256, (n_envs, px, px, 3), dtype=np.uint8)
    plan = planner.plan(None, frames, jax.random.key(0))
    assert plan.shape[:2] == (n_envs, planner.plan_frames)
    sync()
    return seconds_per_call(lambda: planner.plan(None, frames, jax.random.key(1)), repeats, sync, warmup=False)


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tiny", action="store_true", help="tiny models, CPU-sized (default: AnimateDiff size)")
    p.add_argument("--batch", type=int, default=None, help="envs planned together (default 15 = 5 seeds x 3; tiny 4)")
    p.add_argument("--ddim", type=int, default=None, help="DDIM steps per plan (default 25; tiny 5)")
    p.add_argument("--dtype", default="bfloat16", help=f"AnimateDiff dtype, from {list(DTYPES)} (CPU: float32)")
    p.add_argument("--repeats", type=int, default=None)
    p.add_argument("--max-steps", type=int, default=200)
    args = p.parse_args()
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.type == "cpu":
        torch.set_num_threads(1)
        args.dtype = "float32"
    batch = args.batch or (4 if args.tiny else TABLE_SEEDS * TABLE_ROLLOUTS)
    ddim = args.ddim or (5 if args.tiny else 25)
    repeats = args.repeats or (2 if args.tiny else 3)
    latent = 16 if args.tiny else 64
    frames = 3 if args.tiny else 8
    ad = build_animatediff(args.tiny, latent, frames + 1, args.dtype, device)
    px = latent * ad.vae_scale_factor
    small_score, small_text_dim, n_small = make_indomain(args.tiny, latent, frames)
    text_dim = (TINY_UNET if args.tiny else SD15_UNET)["cross_attention_dim"]
    sync = (lambda: torch.cuda.synchronize(device)) if device.type == "cuda" else (lambda: None)
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"
    print(f"device {device} ({name}), jax {jax.devices()[0].platform}; AnimateDiff "
          f"{sum(q.numel() for q in ad.unet.parameters()) / 1e6:.2f}M {args.dtype}, in-domain {n_small / 1e6:.2f}M; "
          f"{px} px frames, {latent}^2 latents, {frames} planned frames, {ddim} DDIM steps", flush=True)
    rows = [["envs per call", "s / call", "plans/s", "speedup", "table plans", "projected table"]]
    single = batched = None
    for n in (1, batch):
        sec = time_plans(planner_for(n, ad, (small_score, small_text_dim), text_dim, ddim, device), n, px, repeats, sync)
        plans_per_s = n / sec
        if n == 1:
            single = plans_per_s
            calls = TABLE_TASKS * TABLE_SEEDS * TABLE_ROLLOUTS * args.max_steps
        else:
            batched = plans_per_s
            calls = TABLE_TASKS * args.max_steps * -(-TABLE_SEEDS * TABLE_ROLLOUTS // n)
        rows.append([str(n), f"{sec:.3f}", f"{plans_per_s:.3f}", f"{plans_per_s / single:.1f}x",
                     str(TABLE_TASKS * TABLE_SEEDS * TABLE_ROLLOUTS * args.max_steps), f"{calls * sec / 3600:.2f} h"])
        print(" | ".join(rows[-1]), flush=True)
    print(markdown_table(rows))
    print(f"batched / one-at-a-time plans/s: {batched / single:.1f}x (table = {TABLE_TASKS} tasks x {TABLE_SEEDS} "
          f"seeds x {TABLE_ROLLOUTS} rollouts x <= {args.max_steps} steps, one plan per step; upper bound)")


if __name__ == "__main__":
    main()
