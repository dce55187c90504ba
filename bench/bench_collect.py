"""Demonstration collection throughput: demos/s and frames/s of ``a2a collect`` end to end
(batched MJX simulation, expert policy, host rendering, compressed shard writes and checksums),
after a warm-up that compiles each task's step at the batch size. Prints a table.

    python bench/bench_collect.py                 # CPU: configs/collect_tiny.yaml (drawer-open, 64 px)
    python bench/bench_collect.py --paper         # GPU: configs/collect.yaml, the paper's 25 x 7 expert set, 512 px
    python bench/bench_collect.py max_steps=60 render.height=128 render.width=128   # any collect override

On the GPU machine, set up MuJoCo/MJX and the EGL driver as bench/gpu.sh does, then run with --paper.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import tempfile
import time

import jax

import a2a_jax
from a2a_jax.config import load_config
from a2a_jax.data.collect import CollectConfig, collect, metaworld_policy, run_episodes
from a2a_jax.envs.metaworld.env import MetaWorldConfig, make_env
from a2a_jax.tables import markdown_table


def warm_up(cfg: CollectConfig, task: str) -> float:
    """Seconds to compile (or load from the cache) ``task``'s reset, step and policies."""
    t0 = time.perf_counter()
    env = make_env(MetaWorldConfig(task=task, physics=cfg.physics))
    for spec in cfg.policies:
        run_episodes(env, metaworld_policy(task, spec.p_expert), jax.random.PRNGKey(0), cfg.batch_size,
                     max_steps=1, steps_after_success=None, render=cfg.render)
    return time.perf_counter() - t0


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    parser = argparse.ArgumentParser()
    parser.add_argument("--paper", action="store_true", help="the paper's 25 x 7 expert set (configs/collect.yaml)")
    parser.add_argument("overrides", nargs="*", help="collect config overrides, key=value")
    args = parser.parse_args()
    base = load_config(CollectConfig, "collect" if args.paper else "collect_tiny", args.overrides)
    device = jax.devices()[0].device_kind
    r = base.render
    rows = [("task", "episodes", "successful", "frames", "warm-up s", "collect s", "demos/s", "frames/s", "MB")]
    total_eps = total_wins = total_frames = total_s = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for task in base.tasks:
            cfg = dataclasses.replace(base, tasks=(task,), out=str(pathlib.Path(tmp) / task))
            warm = warm_up(cfg, task)
            t0 = time.perf_counter()
            reports = collect(cfg, log=lambda _: None)
            seconds = time.perf_counter() - t0
            eps, frames = sum(x.episodes for x in reports), sum(x.frames for x in reports)
            mb = sum(p.stat().st_size for p in pathlib.Path(cfg.out).rglob("*.npz")) / 2**20
            wins = sum(x.successes for x in reports)
            rows.append((task, str(eps), str(wins), str(frames), f"{warm:.0f}", f"{seconds:.1f}", f"{eps / seconds:.2f}",
                         f"{frames / seconds:.1f}", f"{mb:.1f}"))
            print(rows[-1], flush=True)
            total_eps, total_wins, total_frames = total_eps + eps, total_wins + wins, total_frames + frames
            total_s += seconds
    if len(base.tasks) > 1:
        rows.append(("all", f"{total_eps:.0f}", f"{total_wins:.0f}", f"{total_frames:.0f}", "", f"{total_s:.1f}",
                     f"{total_eps / total_s:.2f}", f"{total_frames / total_s:.1f}", ""))
    print(f"\ndevice: {device}; batch {base.batch_size} envs, <= {base.max_steps} steps, "
          f"{r.height}x{r.width} {'fast' if r.fast else 'default-quality'} renders, policies "
          + ", ".join(f"{p.name} x{p.episodes}" for p in base.policies))
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
