"""Memory of the in-domain model's compiled programs: XLA's memory analysis of each, then one run.

    python bench/indomain_memory.py                            # tiny config (CPU-sized)
    python bench/indomain_memory.py --paper --precision bfloat16 --batches 1,15 --train-batch 16

For every program the planner and the trainer compile (the training step, whole or in
``--microbatches`` sequential parts; one guided ε call and
the whole DDIM sampler at each sampling batch) it prints a marker line to stderr before the
compile, so that whatever XLA logs while compiling (rematerialization, autotuning) lands under
the program that caused it, then one table: arguments, outputs, temporaries and generated code
(GiB, from ``compiled.memory_analysis()``), compile seconds, and the device's peak bytes in use
after one run where the backend reports it.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import a2a_jax  # noqa: E402
from a2a_jax.config import load_config
from a2a_jax.data.latents import synthetic_clips
from a2a_jax.diffusion import SamplerConfig, schedule_from_config
from a2a_jax.models.indomain_unet import IndomainUNet, eps_fn
from a2a_jax.train.indomain import PRECISIONS, IndomainTrainConfig, init_key, init_state, sample_clips, train_step

GIB = 2.0**30


def _peak_gib(device) -> float:
    stats = device.memory_stats() or {}
    return stats.get("peak_bytes_in_use", float("nan")) / GIB


def _measure(name: str, fn, args: tuple, device, run: bool = True) -> tuple:
    """(name, argument, output, temp, code GiB, compile s, peak GiB after one run) of jit(fn)(*args)."""
    print(f"=== compiling {name}", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    try:
        compiled = jax.jit(fn).lower(*args).compile()
    except Exception as e:  # XLA refusing a program too large for the device is a result too
        print(f"=== {name} did not compile: {str(e).splitlines()[0][:200]}", file=sys.stderr, flush=True)
        return (name, *[float("nan")] * 4, time.perf_counter() - t0, float("inf"))
    compile_s = time.perf_counter() - t0
    mem = compiled.memory_analysis()
    sizes = [getattr(mem, f, float("nan")) / GIB for f in
             ("argument_size_in_bytes", "output_size_in_bytes", "temp_size_in_bytes", "generated_code_size_in_bytes")]
    if not run:
        return (name, *sizes, compile_s, float("nan"))
    print(f"=== running {name}", file=sys.stderr, flush=True)
    try:
        jax.block_until_ready(compiled(*args))
        peak = _peak_gib(device)
    except Exception as e:  # an out-of-memory at run time is a result here, not a crash
        print(f"=== {name} failed: {str(e).splitlines()[0][:200]}", file=sys.stderr, flush=True)
        peak = float("inf")
    return (name, *sizes, compile_s, peak)


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--paper", action="store_true", help="paper config (configs/indomain.yaml) instead of the tiny one")
    p.add_argument("--precision", default="float32", choices=sorted(PRECISIONS))
    p.add_argument("--train-batch", type=int, default=None, help="training batch (default: the config's; 0: skip)")
    p.add_argument("--microbatches", default="1", help="training step's sequential parts to compare, e.g. 1,4")
    p.add_argument("--batches", default="1,15", help="sampling batches (envs planned together)")
    p.add_argument("--sample-steps", type=int, default=25)
    p.add_argument("--compile-only", action="store_true", help="memory analysis only, no run (e.g. the paper size on a CPU)")
    args = p.parse_args()

    cfg = load_config(IndomainTrainConfig, "indomain" if args.paper else "indomain_tiny")
    m = cfg.model
    model = IndomainUNet(m, dtype=PRECISIONS[args.precision])
    device = jax.devices()[0]
    train_batch = cfg.batch_size if args.train_batch is None else args.train_batch
    data = synthetic_clips(max(train_batch, 16), m.frames, m.latent_size, 8, m.text_dim, channels=m.latent_channels)
    schedule = schedule_from_config(cfg.schedule)
    latents, text, schedule = jax.device_put((data.latents, data.text, schedule), device)
    state = jax.device_put(init_state(init_key(0), model=model, optim=cfg.optim, text_len=8), device)

    rows = []
    for n in (int(s) for s in args.microbatches.split(",") if train_batch):
        step = functools.partial(train_step, seed=np.int32(0), model=model, optim=cfg.optim, batch_size=train_batch,
                                 text_drop_prob=cfg.text_drop_prob, min_snr_gamma=cfg.min_snr_gamma, microbatches=n)
        rows.append(_measure(f"train step, batch {train_batch} in {n} part{'s' * (n > 1)}",
                             lambda s, x, t, sch: step(s, x, t, sch), (state, latents, text, schedule), device,
                             not args.compile_only))
    sampler = SamplerConfig(num_steps=args.sample_steps, guidance=2.5)
    for b in (int(s) for s in args.batches.split(",")):
        frame, txt = jnp.tile(latents[:1, 0], (b, 1, 1, 1)), jnp.tile(text[:1], (2 * b, 1, 1))
        x = jnp.zeros((2 * b, m.frames, m.latent_size, m.latent_size, m.latent_channels))
        t = jnp.full((2 * b,), 500, jnp.int32)
        cond = {"frame": jnp.concatenate([frame, frame]), "text": txt}
        call = lambda params, x, t, c: eps_fn(model, params, schedule)(x, t, c)
        rows.append(_measure(f"guided eps call, batch {b} (2x{b})", call, (state.ema_params, x, t, cond), device,
                             not args.compile_only))
        plan = lambda params, f, tx: sample_clips(params, f, tx, jax.random.key(0), schedule, model=model, sampler=sampler)
        rows.append(_measure(f"{args.sample_steps}-step DDIM plan, batch {b}", plan, (state.ema_params, frame, txt[:b]),
                             device, not args.compile_only))

    print(f"\nin-domain model, {'paper' if args.paper else 'tiny'} config, {args.precision}; "
          f"device: {device.device_kind} ({device.platform})\n")
    print("| program | args GiB | out GiB | temp GiB | code GiB | compile s | peak in use GiB |\n"
          "|---|---|---|---|---|---|---|")
    for name, a, o, tmp, code, cs, peak in rows:
        print(f"| {name} | {a:.3f} | {o:.3f} | {tmp:.3f} | {code:.4f} | {cs:.1f} | {peak:.2f} |")


if __name__ == "__main__":
    main()
