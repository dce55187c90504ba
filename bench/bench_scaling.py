"""Scaling over the devices of one host (weak scaling: a fixed share per device): batched MJX
MetaWorld env steps and data-parallel in-domain training, at 1, 2, 4, ... devices, with the
efficiency of each added device. Prints a table.

    XLA_FLAGS=--xla_force_host_platform_device_count=4 python bench/bench_scaling.py   # CPU, fake devices
    python bench/bench_scaling.py --devices 1,2,4,8 --envs-per-device 1024 --paper      # a multi-GPU host

Fake CPU devices share the same cores, so CPU numbers only prove the code runs sharded.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import a2a_jax  # noqa: F401  (XLA flags, MUJOCO_GL, compile cache)
import jax

from a2a_jax.config import load_config
from a2a_jax.envs.metaworld.env import make_env
from a2a_jax.envs.metaworld.rollout import expert_policy, rollout
from a2a_jax.parallel import device_mesh, shard_batch
from a2a_jax.report import markdown_table
from a2a_jax.train.indomain import IndomainTrainConfig, synthetic_clips, train


def env_rate(task: str, devices: int, n_envs: int, steps: int) -> float:
    """Env steps/s of the expert rollout with ``n_envs`` split over ``devices``."""
    env = make_env(task)
    state = shard_batch(env.reset(jax.random.PRNGKey(0), n_envs), device_mesh(devices))
    jax.block_until_ready(rollout(env, expert_policy(task), state, steps))
    t0 = time.perf_counter()
    jax.block_until_ready(rollout(env, expert_policy(task), state, steps))
    return n_envs * steps / (time.perf_counter() - t0)


def train_rate(config: str, devices: int, batch: int, steps: int) -> float:
    """Training clips/s of the in-domain model, batch ``batch`` split over ``devices``."""
    with tempfile.TemporaryDirectory() as out:
        overrides = [f"devices={devices}", f"batch_size={batch}", f"steps={steps}", f"ckpt_every={steps}",
                     "sample_every=0", f"log_every={steps}", f"out_dir={out}"]
        cfg = load_config(IndomainTrainConfig, config, overrides)
        data = synthetic_clips(max(batch, 8), cfg.model.frames, cfg.model.latent_size, 4, cfg.model.text_dim)
        train(load_config(IndomainTrainConfig, config, overrides[:-1] + [f"out_dir={out}/warm", "steps=2"]), data)
        t0 = time.perf_counter()
        train(cfg, data)
        return batch * steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--devices", default=None, help="device counts (default 1, 2, ... up to all)")
    p.add_argument("--task", default="drawer-open")
    p.add_argument("--envs-per-device", type=int, default=2)
    p.add_argument("--env-steps", type=int, default=5)
    p.add_argument("--clips-per-device", type=int, default=2)
    p.add_argument("--train-steps", type=int, default=5)
    p.add_argument("--paper", action="store_true", help="paper-size in-domain model (configs/indomain.yaml)")
    args = p.parse_args()
    counts = [int(x) for x in args.devices.split(",")] if args.devices else [
        n for n in (1, 2, 4, 8, 16) if n <= len(jax.devices())]
    config = "indomain" if args.paper else "indomain_tiny"
    rows = [("work", "devices", "per device", "throughput", "efficiency vs 1 device")]
    for name, unit, per_device, rate in (
        (f"MJX {args.task} env steps", "env steps/s", args.envs_per_device,
         lambda n: env_rate(args.task, n, n * args.envs_per_device, args.env_steps)),
        (f"{config} training", "clips/s", args.clips_per_device,
         lambda n: train_rate(config, n, n * args.clips_per_device, args.train_steps)),
    ):
        base = None
        for n in counts:
            r = rate(n)
            base = base or r
            rows.append((name, str(n), str(per_device), f"{r:,.1f} {unit}", f"{r / (n * base):.0%}"))
            print(rows[-1], flush=True)
    print(f"\ndevice: {jax.devices()[0].device_kind} x {len(jax.devices())}")
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
