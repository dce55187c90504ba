"""The stand-in prior's costs on this machine: corpus collection rate (``a2a collect
config=collect_corpus``: metaworld's CPU envs and scripted policies, host rendering, compressed
shards) and prior training steps/s (the shipped :class:`a2a_jax.train.prior.PriorConfig` model, one
jitted ``train_step`` after its compile), and the prior's forward calls/s (one ε pair, as a
planner asks). Prints a table naming the device.

    python bench/bench_prior.py                          # 3 corpus tasks x 5 episodes, batch 16 and 64
    python bench/bench_prior.py --tasks 10 --batches 16 64 256
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np

import a2a_jax
from a2a_jax.config import load_config
from a2a_jax.data.collect import CollectConfig, collect
from a2a_jax.diffusion.schedule import schedule_from_config
from a2a_jax.models.indomain_unet import IndomainUNet, param_count
from a2a_jax.tables import markdown_table
from a2a_jax.train.indomain import init_key, init_state, train_step
from a2a_jax.train.prior import PriorConfig, PriorTrainConfig, init_prior, prior_text


def corpus_rate(n_tasks: int) -> tuple[int, int, float]:
    """(episodes, frames, seconds) of collecting the corpus' first ``n_tasks`` tasks."""
    cfg = load_config(CollectConfig, "collect_corpus")
    with tempfile.TemporaryDirectory() as tmp:
        cfg = dataclasses.replace(cfg, tasks=cfg.tasks[:n_tasks], out=str(pathlib.Path(tmp) / "corpus"))
        t0 = time.perf_counter()
        reports = collect(cfg, log=lambda _: None)
        return sum(r.episodes for r in reports), sum(r.frames for r in reports), time.perf_counter() - t0


def train_rate(cfg: PriorConfig, batch: int, steps: int) -> tuple[float, float]:
    """(compile seconds, steps/s) of the prior's train_step at ``batch``."""
    tcfg = PriorTrainConfig(prior=cfg, batch_size=batch)
    model = IndomainUNet(cfg.model)
    rng = np.random.default_rng(0)
    c = cfg.model
    latents = jnp.asarray(rng.standard_normal((256, 1 + c.frames, c.latent_size, c.latent_size, 4)), jnp.float32)
    text = jnp.asarray(prior_text(cfg, [f"caption {i}" for i in range(256)]))
    schedule = schedule_from_config(cfg.schedule)
    state = init_state(init_key(0), model=model, optim=tcfg.optim, text_len=cfg.text_len)
    kw = dict(model=model, optim=tcfg.optim, batch_size=batch, text_drop_prob=0.1, min_snr_gamma=5.0)
    t0 = time.perf_counter()
    state, m = train_step(state, latents, text, schedule, np.int32(0), **kw)
    m["loss"].block_until_ready()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(steps):
        state, m = train_step(state, latents, text, schedule, np.int32(0), **kw)
    m["loss"].block_until_ready()
    return compile_s, steps / (time.perf_counter() - t0)


def forward_rate(cfg: PriorConfig, batch: int, calls: int) -> float:
    """ε pairs (conditional + unconditional) per second for ``batch`` plans."""
    prior = init_prior(cfg)
    score = prior.score_model
    c = cfg.model
    x = jnp.zeros((batch, c.frames, c.latent_size, c.latent_size, 4))
    cond = prior.cond(["a robot arm pushing a puck"] * batch, x[:, 0])
    t = jnp.full((batch,), 500, jnp.int32)
    jax.block_until_ready(score.pair_fn(x, t, cond))
    t0 = time.perf_counter()
    for _ in range(calls):
        out = score.pair_fn(x, t, cond)
    jax.block_until_ready(out)
    return calls / (time.perf_counter() - t0)


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    parser = argparse.ArgumentParser()
    parser.add_argument("--tasks", type=int, default=3, help="corpus tasks to collect (5 episodes each)")
    parser.add_argument("--batches", type=int, nargs="+", default=[16, 64], help="training batch sizes")
    parser.add_argument("--steps", type=int, default=5, help="timed training steps per batch size")
    args = parser.parse_args()
    device = jax.devices()[0].device_kind
    cfg = PriorConfig()
    rows = [("what", "size", "rate", "unit", "compile s")]
    if args.tasks:
        eps, frames, s = corpus_rate(args.tasks)
        rows.append(("corpus collection", f"{args.tasks} tasks, {eps} episodes", f"{eps / s:.2f}", "episodes/s", ""))
        rows.append(("corpus collection", f"{frames} frames (64x64)", f"{frames / s:.1f}", "frames/s", ""))
    for b in args.batches:
        compile_s, rate = train_rate(cfg, b, args.steps)
        rows.append(("prior training", f"batch {b}", f"{rate:.2f}", "steps/s", f"{compile_s:.0f}"))
    rows.append(("prior forward (ε pair)", "1 plan", f"{forward_rate(cfg, 1, args.steps):.2f}", "calls/s", ""))
    n = param_count(init_prior(cfg).params)
    print(f"\ndevice: {device}; prior {n / 1e6:.2f}M parameters, 8 frames of 16x16x4 latents")
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
