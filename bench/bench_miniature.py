"""Benchmark of the miniature (``a2a quickstart``): plans/s of every method at the CPU size
(``configs/quickstart.yaml``) and the GPU size (``configs/miniature_gpu.yaml``),
then the stand-in prior's training steps/s and the corpus collection rate
(``bench/bench_prior.py``'s measurements).

    python bench/bench_miniature.py                     # both sizes
    python bench/bench_miniature.py --sizes quickstart --corpus-tasks 0  # one size, no corpus

One plan = ``VideoPlanner.plan`` for all envs of a task at once (seeds x rollouts of the
config): codec encode of the current frames, the config's DDIM steps of the composed score
(jitted whole: both models are JAX), decode of the planned frames. Models have the configs of
the size's in-domain model and prior, untrained (speed does not depend on the weights). Env
stepping, rendering and the inverse dynamics model are not included.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import jax  # noqa: E402
import numpy as np  # noqa: E402
from bench_prior import corpus_rate, train_rate  # noqa: E402  (bench/ is on sys.path: this script's folder)
from timing import seconds_per_call  # noqa: E402

import a2a_jax
from a2a_jax.config import load_config  # noqa: E402
from a2a_jax.eval.miniature import METHODS, MiniatureConfig, plan_config, plan_methods, untrained_run  # noqa: E402
from a2a_jax.eval.plan_success import build_planner, load_method  # noqa: E402
from a2a_jax.tables import markdown_table  # noqa: E402
from a2a_jax.train.indomain import IndomainTrainConfig  # noqa: E402
from a2a_jax.train.prior import PriorConfig, init_prior, save_prior  # noqa: E402


def plans_per_s(cfg: MiniatureConfig, root: str, repeats: int) -> list[list[str]]:
    import pathlib

    out = pathlib.Path(root)
    prior = str(save_prior(init_prior(PriorConfig()), out / "prior"))  # the shipped prior's config
    save_prior(init_prior(PriorConfig()), out / "prior_finetuned" / "prior")
    untrained_run(load_config(IndomainTrainConfig, cfg.indomain), out / "indomain")
    n = len(cfg.planning.seeds) * cfg.planning.rollouts
    evalcfg = plan_config(cfg, plan_methods(cfg, prior, out), out)
    px = cfg.render.height
    frames = np.random.default_rng(0).integers(0, 256, (n, px, cfg.render.width, 3), dtype=np.uint8)
    rows = []
    for method in evalcfg.methods:
        planner = build_planner(evalcfg, method, None, cfg.seen_tasks[0], n, load_method(evalcfg, method), None, None)
        t0 = time.perf_counter()
        jax.block_until_ready(planner.plan(None, frames, jax.random.key(0)))
        compile_s = time.perf_counter() - t0
        per = seconds_per_call(lambda: planner.plan(None, frames, jax.random.key(1)), repeats, warmup=False)
        rows.append([method.name, str(n), f"{px}x{cfg.render.width}", str(cfg.planning.ddim_steps),
                     f"{compile_s:.1f}", f"{1 / per:.2f}", f"{n / per:.1f}"])
    return rows


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", default=["quickstart", "miniature_gpu"])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--corpus-tasks", type=int, default=2, help="corpus tasks collected (5 episodes each); 0: skip")
    ap.add_argument("--prior-batches", type=int, nargs="*", default=[4, 16], help="prior training batch sizes")
    args = ap.parse_args()
    dev = jax.devices()[0]
    print(f"device: {dev.platform} {dev.device_kind}, {os.cpu_count()} CPU cores; load {os.getloadavg()[0]:.1f}")
    for size in args.sizes:
        cfg = load_config(MiniatureConfig, size)
        with tempfile.TemporaryDirectory() as root:
            rows = plans_per_s(cfg, root, args.repeats)
        print(f"\n{size}: seen {list(cfg.seen_tasks)}, unseen {list(cfg.unseen_tasks)}")
        print(markdown_table([["method", "envs", "frames", "DDIM steps", "first call s", "plans/s", "env-plans/s"]]
                             + rows))
    print(f"\nmethods: {', '.join(METHODS.values())}; one plan = all envs of a task in one call")
    rows = [["what", "size", "rate", "unit", "compile s"]]
    for b in args.prior_batches:
        compile_s, rate = train_rate(PriorConfig(), b, args.repeats)
        rows.append(["prior training", f"batch {b}", f"{rate:.2f}", "steps/s", f"{compile_s:.0f}"])
    if args.corpus_tasks:
        eps, frames, s = corpus_rate(args.corpus_tasks)
        rows.append(["corpus collection", f"{args.corpus_tasks} tasks, {eps} episodes", f"{eps / s:.2f}", "episodes/s", ""])
        rows.append(["corpus collection", f"{frames} frames (64x64)", f"{frames / s:.1f}", "frames/s", ""])
    print("\n" + markdown_table(rows))


if __name__ == "__main__":
    main()
