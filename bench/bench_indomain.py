"""Benchmark of the in-domain latent video model: training throughput and DDIM plan latency.

    python bench/bench_indomain.py                        # tiny config (CPU-sized)
    python bench/bench_indomain.py --paper --precision bfloat16   # paper config (108.84M), for the GPU

Prints one table: training steps/s and achieved TFLOP/s (FLOPs of the train step from the lowered
program's cost analysis) against a measured square-matmul rate of the same dtype on the same device,
and the wall time of one 25-step DDIM plan with classifier-free guidance (2 model evaluations
per step) at each sampling batch size.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
from timing import seconds_per_call

import a2a_jax  # noqa: E402
from a2a_jax.config import load_config
from a2a_jax.data.latents import synthetic_clips
from a2a_jax.diffusion import SamplerConfig, schedule_from_config
from a2a_jax.models import IndomainUNet, param_count
from a2a_jax.train.indomain import PRECISIONS, IndomainTrainConfig, init_key, init_state, sample_clips, train_step


def _flops(lowered) -> float:
    """FLOPs of a lowered program, counted on its StableHLO before XLA compiles it: the compiled
    program's count leaves out what the GPU backend hands to library calls (cuDNN convolutions,
    cuBLAS matmuls): 0.608 of 40.86 TFLOP for the paper model's step on an H200."""
    cost = lowered.cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost
    return float(cost.get("flops", 0.0)) if cost else 0.0


def matmul_tflops(n: int, dtype) -> float:
    a = jnp.ones((n, n), dtype)
    f = jax.jit(lambda a: a @ a)
    return 2 * n**3 / seconds_per_call(lambda: f(a), 5, best=True) / 1e12


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--paper", action="store_true", help="paper config (configs/indomain.yaml) instead of the tiny one")
    p.add_argument("--precision", default="float32", choices=sorted(PRECISIONS))
    p.add_argument("--batch", type=int, default=None, help="training batch (default: the config's)")
    p.add_argument("--steps", type=int, default=10, help="timed training steps")
    p.add_argument("--microbatches", type=int, default=1, help="sequential parts of each step's batch")
    p.add_argument("--sample-batches", default="1,64")
    p.add_argument("--sample-steps", type=int, default=25)
    p.add_argument("--matmul", type=int, default=None, help="side of the reference matmul (default 8192 GPU, 1024 CPU)")
    args = p.parse_args()

    cfg = load_config(IndomainTrainConfig, "indomain" if args.paper else "indomain_tiny")
    m, dtype = cfg.model, PRECISIONS[args.precision]
    batch = args.batch or cfg.batch_size
    if args.microbatches < 1 or batch % args.microbatches:
        p.error(f"--microbatches {args.microbatches} must divide the training batch {batch}")
    model = IndomainUNet(m, dtype=dtype)
    device = jax.devices()[0]
    data = synthetic_clips(max(batch, 16), m.frames, m.latent_size, 8, m.text_dim, channels=m.latent_channels)
    schedule = schedule_from_config(cfg.schedule)
    latents, text, schedule, seed = jax.device_put((data.latents, data.text, schedule, np.int32(0)), device)
    state = jax.device_put(init_state(init_key(0), model=model, optim=cfg.optim, text_len=8), device)
    n_params = param_count(state.params)

    static = dict(model=model, optim=cfg.optim, batch_size=batch, text_drop_prob=cfg.text_drop_prob,
                  min_snr_gamma=cfg.min_snr_gamma, microbatches=args.microbatches)
    t0 = time.perf_counter()
    lowered = train_step.lower(state, latents, text, schedule, seed, **static)
    step = lowered.compile()  # the timed steps run this program (a jit call would compile it again)
    compile_s = time.perf_counter() - t0
    # the cost analysis does not count inside the parts' scan (0 FLOPs in 4 parts on an H200): count
    # the same batch's one-part program, the same arithmetic
    step_flops = _flops(lowered if args.microbatches == 1 else
                        train_step.lower(state, latents, text, schedule, seed, **{**static, "microbatches": 1}))
    for _ in range(2):
        state, metrics = step(state, latents, text, schedule, seed)
    jax.block_until_ready(metrics)
    t = time.perf_counter()
    for _ in range(args.steps):
        state, metrics = step(state, latents, text, schedule, seed)
    jax.block_until_ready((state, metrics))
    steps_per_s = args.steps / (time.perf_counter() - t)

    on_gpu = device.platform == "gpu"
    mm_n = args.matmul or (8192 if on_gpu else 1024)
    mm = matmul_tflops(mm_n, dtype)

    sampler = SamplerConfig(num_steps=args.sample_steps, guidance=2.5)
    plans = {}
    for b in (int(s) for s in args.sample_batches.split(",")):
        frame, txt = jnp.tile(latents[:1, 0], (b, 1, 1, 1)), jnp.tile(text[:1], (b, 1, 1))
        run = lambda: sample_clips(state.ema_params, frame, txt, jax.random.key(0), schedule, model=model,
                                   sampler=sampler)
        plans[b] = seconds_per_call(run, 3, best=True)

    achieved = step_flops * steps_per_s / 1e12
    print(f"\nin-domain model, {'paper' if args.paper else 'tiny'} config: {n_params / 1e6:.2f}M parameters, "
          f"{m.frames}+1 frames of {m.latent_size}x{m.latent_size}x{m.latent_channels} latents, {args.precision}")
    print(f"device: {device.device_kind} ({device.platform}); train-step compile {compile_s:.1f} s\n")
    rows = [
        ("training batch", f"{batch} in {args.microbatches} part(s)"),
        ("training steps/s", f"{steps_per_s:.3f}"),
        ("TFLOP per step (StableHLO cost analysis)", f"{step_flops / 1e12:.4g}"),
        ("achieved TFLOP/s", f"{achieved:.4g}"),
        (f"{mm_n}^3 {args.precision} matmul TFLOP/s", f"{mm:.4g}"),
        ("achieved / matmul rate", f"{achieved / mm:.1%}"),
    ]
    rows += [(f"{args.sample_steps}-step DDIM plan (CFG 2.5), batch {b}", f"{s:.3f} s ({b * args.sample_steps * 2 / s:.1f} clip-evals/s)")
             for b, s in plans.items()]
    width = max(len(k) for k, _ in rows)
    print(f"| {'metric':<{width}} | value |\n|{'-' * (width + 2)}|-------|")
    for k, v in rows:
        print(f"| {k:<{width}} | {v} |")


if __name__ == "__main__":
    main()
