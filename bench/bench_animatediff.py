"""Benchmark of one composed denoising step: AnimateDiff (torch, cond + uncond in one call) + the
in-domain model (JAX), across DLPack, as the planner runs it (``ddim_loop(jit=False)``).

    python bench/bench_animatediff.py --tiny                  # CPU smoke size (tiny UNets)
    python bench/bench_animatediff.py                         # GPU: full-size, random weights
    python bench/bench_animatediff.py --variants eager,graph,max-autotune --channels-last

Full size = SD 1.5 UNet config + motion adapter v1-5-2 config (1,312.73M parameters), built from
configs with random weights (no download), and the paper's in-domain UNet (configs/indomain.yaml).
Per (latent size, dtype, UNet variant, batch) the table gives:

* ``step ms`` / ``frames/s``: wall time of one composed IPA step (AnimateDiff on 2B, in-domain on
  2B, eq. 3, DDIM update), mean over ``--steps`` steps of the real Python-loop sampler;
  frames/s = B·F / step (F = 8 + 1 frames).
* ``unet ms``: the batched AnimateDiff call alone; ``indomain ms``: the jitted in-domain pair.
* ``dlpack %``: the boundary (x_t and t to torch, the ε pair to JAX, with the stream syncs and the
  layout/dtype copies around them) as a share of the step; goal ≤ 1 %.
* ``TFLOP/s`` and ``% matmul``: UNet FLOPs (torch FlopCounterMode, counted once per size at B = 1
  and scaled by B) over ``unet ms``, against a square matmul of the same dtype measured here.

Variants of the UNet call: ``eager``; ``graph`` (eager replayed as a CUDA graph);
``compile`` (torch.compile default); ``max-autotune`` (inductor autotuning, with its own CUDA
graphs); ``autotune-graph`` (max-autotune-no-cudagraphs + our CUDA graph). SDPA attention always;
``--channels-last`` for channels_last weights. Out-of-memory cells print ``OOM``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import a2a_jax  # noqa: E402
from a2a_jax import share_accelerator_with_torch  # noqa: E402

share_accelerator_with_torch()  # before JAX starts: torch shares the GPU

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import torch  # noqa: E402
from timing import seconds_per_call  # noqa: E402

from a2a_jax.composition import CompositionConfig, composed_eps_fn, indomain_score_model  # noqa: E402
from a2a_jax.config import load_config  # noqa: E402
from a2a_jax.diffusion import ddim_loop, ddim_timesteps, make_schedule  # noqa: E402
from a2a_jax.models import IndomainUNet, init_params, param_count  # noqa: E402
from a2a_jax.tables import markdown_table  # noqa: E402
from a2a_jax.train.indomain import IndomainTrainConfig  # noqa: E402
from ports.animatediff import DTYPES, AnimateDiff, AnimateDiffConfig, animatediff_score_model, unet_pair  # noqa: E402
from ports.dlpack import jax_to_torch, torch_to_jax  # noqa: E402
from ports.tiny_checkpoints import ADAPTER_V152, SD15_UNET  # noqa: E402

VARIANTS = {  # name -> (torch.compile mode or "", our CUDA graph)
    "eager": ("", False),
    "graph": ("", True),
    "compile": ("default", False),
    "max-autotune": ("max-autotune", False),
    "autotune-graph": ("max-autotune-no-cudagraphs", True),
}

TINY_UNET = dict(
    sample_size=8, block_out_channels=(32, 64), layers_per_block=2, cross_attention_dim=32, attention_head_dim=8,
    down_block_types=("CrossAttnDownBlock2D", "DownBlock2D"), up_block_types=("UpBlock2D", "CrossAttnUpBlock2D"),
    norm_num_groups=32,
)
TINY_ADAPTER = dict(block_out_channels=(32, 64), motion_layers_per_block=2, motion_num_attention_heads=4,
                    motion_norm_num_groups=32, motion_max_seq_length=32)


def build_unet(tiny: bool, device: torch.device):
    """UNetMotionModel with random weights from configs, built on ``device`` (float32)."""
    from diffusers import MotionAdapter, UNet2DConditionModel, UNetMotionModel

    torch.manual_seed(0)
    with device:
        unet2d = UNet2DConditionModel(**(TINY_UNET if tiny else SD15_UNET))
        adapter = MotionAdapter(**(TINY_ADAPTER if tiny else ADAPTER_V152))
        unet = UNetMotionModel.from_unet2d(unet2d, adapter)
    return unet.eval().requires_grad_(False)


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def timed(fn, device, repeats: int) -> float:
    """Mean seconds per call of ``fn`` over ``repeats`` calls, after one warm-up call."""
    return seconds_per_call(fn, repeats, lambda: sync(device))


def matmul_tflops(n: int, dtype: torch.dtype, device: torch.device) -> float:
    a = torch.randn(n, n, device=device, dtype=dtype)
    return 2 * n**3 / timed(lambda: a @ a, device, 5) / 1e12


def unet_flops(ad: AnimateDiff, x, t, cond) -> float:
    from torch.utils.flop_counter import FlopCounterMode

    counter = FlopCounterMode(display=False)
    with torch.no_grad(), counter:
        unet_pair(ad, x, t, cond)
    return float(counter.get_total_flops())


def boundary_seconds(x_jax, t_jax, eps_torch, device, dtype, repeats) -> float:
    """The per-step DLPack hand-over with its layout/dtype copies, as pair_fn does it."""

    def hand_over():
        x = jax_to_torch(x_jax).to(device).permute(0, 4, 1, 2, 3).to(dtype)
        jax_to_torch(t_jax)
        eps = eps_torch.permute(0, 2, 3, 4, 1).to(torch.float32, memory_format=torch.contiguous_format)
        a, b = eps.chunk(2)
        torch_to_jax(a), torch_to_jax(b)
        return x

    return timed(hand_over, device, repeats)


def run_cell(unet_variant, indomain, small_text_dim, latent, frames, batch, dtype_name, device, args, flops_per_sample):
    dtype = DTYPES[dtype_name]
    cfg = AnimateDiffConfig(dtype=dtype_name, num_frames=frames, latent_size=latent, cuda_graphs=unet_variant[1])
    ad = AnimateDiff(cfg=cfg, tokenizer=None, text_encoder=None, vae=None, unet=unet_variant[0], scheduler=None,
                     controlnet=None, pipeline=None, schedule=make_schedule(), device=device, dtype=dtype)
    large = animatediff_score_model(ad)
    small = indomain
    fn, _ = composed_eps_fn(CompositionConfig("ipa"), small, large)
    k = jax.random.split(jax.random.key(batch), 4)
    B, D = batch, args.text_dim
    x = jax.random.normal(k[0], (B, frames, latent, latent, 4))
    embeds = torch.randn(2 * B * frames, 77, D, device=device, dtype=dtype)
    small_cond = {"frame": jax.random.normal(k[1], (B, latent, latent, 4)),
                  "text": jax.random.normal(k[2], (B, 77, small_text_dim))}
    cond = {"small": small_cond, "large": {"embeds": embeds}}
    ts, prev = ddim_timesteps(1000, args.steps)
    final = small.schedule.alphas_cumprod[0]
    step = timed(lambda: ddim_loop(fn, small.schedule, x, cond, ts, prev, final_alpha_cumprod=final, jit=False),
                 device, 1) / args.steps
    xt = jax_to_torch(x).to(device).permute(0, 4, 1, 2, 3).to(dtype)
    tt = torch.full((B,), 500, device=device, dtype=torch.int32)
    with torch.no_grad():
        unet_s = timed(lambda: unet_pair(ad, xt, tt, cond["large"]), device, args.repeats) if not cfg.cuda_graphs else None
        if cfg.cuda_graphs:
            from ports.animatediff import CudaGraphed

            g = CudaGraphed(lambda a, b, c: unet_pair(ad, a, b, {"embeds": c}))
            unet_s = timed(lambda: g(xt, tt, embeds), device, args.repeats)
        eps_t = unet_pair(ad, xt, tt, cond["large"])
    tj = jnp.full((B,), 500, jnp.int32)
    small_s = timed(lambda: small.pair_fn(x[:, 1:], tj, small_cond)[0], device, args.repeats)
    dl = boundary_seconds(x, tj, eps_t, device, dtype, args.repeats)
    tflops = flops_per_sample * B / unet_s / 1e12
    return step, unet_s, small_s, dl, tflops


def pair_program_gb(small, text_dim: int, latent: int) -> float:
    """GB of temporary buffers XLA's memory analysis gives the in-domain pair program at B = 1."""
    x = jax.ShapeDtypeStruct((1, small.num_frames, latent, latent, 4), jnp.float32)
    cond = {"frame": jax.ShapeDtypeStruct((1, latent, latent, 4), jnp.float32),
            "text": jax.ShapeDtypeStruct((1, 77, text_dim), jnp.float32)}
    compiled = jax.jit(small.pair_fn).lower(x, jax.ShapeDtypeStruct((1,), jnp.int32), cond).compile()
    return compiled.memory_analysis().temp_size_in_bytes / 1e9


def make_indomain(tiny: bool, latent: int, frames: int):
    cfg = load_config(IndomainTrainConfig, "indomain_tiny" if tiny else "indomain")
    mcfg = dataclasses.replace(cfg.model, latent_size=latent, frames=frames, max_text_len=max(cfg.model.max_text_len, 77))
    model = IndomainUNet(mcfg)
    params = init_params(model, jax.random.key(0), text_len=77)
    return indomain_score_model(model, params, make_schedule()), mcfg.text_dim, param_count(params)


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tiny", action="store_true", help="tiny UNets, CPU-sized (default: full size)")
    p.add_argument("--latents", default=None, help="latent sides, e.g. 64,32 (default 64,32; tiny 16)")
    p.add_argument("--batches", default=None, help="batch sizes (default 1,4,16,64; tiny 1,2)")
    p.add_argument("--dtypes", default=None, help=f"from {list(DTYPES)} (default bfloat16,float16; tiny float32)")
    p.add_argument("--variants", default=None, help=f"from {list(VARIANTS)} (default eager,graph; tiny eager)")
    p.add_argument("--channels-last", action="store_true")
    p.add_argument("--steps", type=int, default=3, help="composed sampler steps timed per cell")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--matmul", type=int, default=None, help="side of the reference matmul (default 8192 GPU, 512 CPU)")
    args = p.parse_args()
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.type == "cpu":
        torch.set_num_threads(1)
    latents = [int(v) for v in (args.latents or ("16" if args.tiny else "64,32")).split(",")]
    batches = [int(v) for v in (args.batches or ("1,2" if args.tiny else "1,4,16,64")).split(",")]
    variants = (args.variants or ("eager" if args.tiny or device.type == "cpu" else "eager,graph")).split(",")
    for v in variants:
        if v not in VARIANTS:
            raise SystemExit(f"unknown variant {v!r}; expected one of {list(VARIANTS)}")
        if VARIANTS[v][1] and device.type != "cuda":
            raise SystemExit(f"variant {v!r} needs a CUDA device")
    args.text_dim = TINY_UNET["cross_attention_dim"] if args.tiny else SD15_UNET["cross_attention_dim"]
    base = build_unet(args.tiny, device)
    n_params = sum(q.numel() for q in base.parameters())
    print(f"device {device} ({torch.cuda.get_device_name(device) if device.type == 'cuda' else 'cpu'}), "
          f"jax {jax.__version__} {jax.devices()[0].platform}, torch {torch.__version__}; "
          f"AnimateDiff UNet {n_params / 1e6:.2f}M params", flush=True)

    smalls = {latent: make_indomain(args.tiny, latent, 3 if args.tiny else 8) for latent in latents}
    rows = [["latent", "dtype", "variant", "batch", "step ms", "frames/s", "unet ms", "indomain ms", "dlpack %",
             "TFLOP/s", "% matmul"]]
    for dtype_name in (args.dtypes or ("float32" if args.tiny else "bfloat16,float16")).split(","):
        dtype = DTYPES[dtype_name]
        peak = matmul_tflops(args.matmul or (8192 if device.type == "cuda" else 512), dtype, device)
        print(f"{dtype_name} matmul: {peak:.3g} TFLOP/s", flush=True)
        unet = base.to(dtype)
        if args.channels_last:
            unet = unet.to(memory_format=torch.channels_last)
        for latent in latents:
            small, small_text_dim, n_small = smalls[latent]
            frames = small.num_frames + 1
            ad1 = AnimateDiff(cfg=AnimateDiffConfig(num_frames=frames, latent_size=latent), tokenizer=None,
                              text_encoder=None, vae=None, unet=unet, scheduler=None, controlnet=None, pipeline=None,
                              schedule=make_schedule(), device=device, dtype=dtype)
            x1 = torch.randn(1, 4, frames, latent, latent, device=device, dtype=dtype)
            e1 = torch.randn(2 * frames, 77, args.text_dim, device=device, dtype=dtype)
            flops = unet_flops(ad1, x1, torch.full((1,), 500, device=device, dtype=torch.int32), {"embeds": e1})
            print(f"latent {latent}: {flops / 1e12 / (2 * frames):.4g} TFLOP per frame-eval, in-domain "
                  f"{n_small / 1e6:.2f}M params, its pair program {pair_program_gb(small, small_text_dim, latent):.2f} "
                  "GB of temporaries at B = 1", flush=True)
            for v in variants:
                mode, graphs = VARIANTS[v]
                model = torch.compile(unet, mode=mode, dynamic=False) if mode else unet
                for batch in batches:
                    try:
                        step, unet_s, small_s, dl, tf = run_cell((model, graphs), small, small_text_dim, latent, frames, batch,
                                                                 dtype_name, device, args, flops)
                    except torch.OutOfMemoryError:
                        rows.append([str(latent), dtype_name, v, str(batch)] + ["OOM"] * 7)
                        torch.cuda.empty_cache()
                        continue
                    rows.append([str(latent), dtype_name, v, str(batch), f"{step * 1e3:.1f}",
                                 f"{batch * frames / step:.1f}", f"{unet_s * 1e3:.1f}", f"{small_s * 1e3:.1f}",
                                 f"{100 * dl / step:.2f}", f"{tf:.3g}", f"{100 * tf / peak:.1f}"])
                    print(" | ".join(rows[-1]), flush=True)
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
