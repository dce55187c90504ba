"""Benchmark of the grid executor over Ray (a2a_jax.grid): Ray's start-up on this machine, its
overhead per cell, and cells/s of a CPU-bound fake grid (each cell ``--cell-s`` seconds of
numpy work) in this process, on 1 and 2 local Ray workers and on a simulated 2-node cluster
(``ray.cluster_utils.Cluster``, one CPU per node); with ``--eval-plan`` also eval-plan's tiny grid
(tests/test_grid.py's: the oracle and an untrained in-domain model on 2 tasks, 4 cells) in this
process and on 2 local workers.

    python bench/bench_grid.py                 # the table (a 2-core CPU: about 2 minutes)
    python bench/bench_grid.py --eval-plan     # plus eval-plan's tiny grid
    python bench/bench_grid.py --tiny          # seconds: a smoke run
    python bench/bench_grid.py --tiny --eval-plan --tasks 4 --gpus-per-cell 0.5   # one GPU: 1 vs 2 workers
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from typing import Callable

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

import numpy as np  # noqa: E402

import a2a_jax  # noqa: E402
from a2a_jax.errors import UserError  # noqa: E402
from a2a_jax.grid import Cell, GridConfig, run_grid  # noqa: E402
from a2a_jax.tables import markdown_table  # noqa: E402


def busy(seconds: float, log) -> float:
    """``seconds`` of one core's numpy work (a cell that computes, not sleeps)."""
    a, t0 = np.random.default_rng(0).standard_normal((64, 64)), time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        a = np.tanh(a @ a.T / 64)
    return float(a[0, 0])


def grid_seconds(cells: int, cell_s: float, cfg: GridConfig) -> tuple[float, float]:
    """``(wall seconds, seconds per cell between the first and the last cell done)`` of a busy grid."""
    done = []
    t0 = time.perf_counter()
    run_grid([Cell(("busy", i), busy, (cell_s,)) for i in range(cells)], cfg,
             lambda c, r: done.append(time.perf_counter()), log=lambda s: None)
    return time.perf_counter() - t0, (done[-1] - done[0]) / max(len(done) - 1, 1)


def busy_row(name: str, args, grid: GridConfig, here: float) -> list[str]:
    wall, per = grid_seconds(args.cells, args.cell_s, grid)
    return [f"busy cells, {name}", str(args.cells), f"{wall:.2f}", f"{args.cells / wall:.2f}",
            f"{here / wall:.2f}x this process; {1 / per:.2f} cells/s first to last done"]


def device() -> str:
    name = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")), "CPU")
    return f"{name}, {len(os.sched_getaffinity(0))} cores"


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=16)
    ap.add_argument("--cell-s", type=float, default=2.0, help="seconds of work per fake cell")
    ap.add_argument("--eval-plan", action="store_true", help="also eval-plan's tiny grid")
    ap.add_argument("--tiny", action="store_true", help="a smoke run: 4 cells of 0.1 s, no cluster")
    ap.add_argument("--tasks", type=int, default=1, choices=range(1, len(EVAL_PLAN_TASKS) + 1),
                    help="eval-plan grid's tasks (2 cells each)")
    ap.add_argument("--gpus-per-cell", type=float, default=0.0,
                    help="eval-plan on Ray with this share of a GPU per worker (0.5 on one card: 1 and 2 workers)")
    args = ap.parse_args()
    if not 0 <= args.gpus_per_cell <= 1:
        ap.error(f"--gpus-per-cell {args.gpus_per_cell:g}: a share of one GPU, between 0 and 1")
    if args.tiny:
        args.cells, args.cell_s = 4, 0.1
    import ray

    rows = [["what", "cells", "seconds", "cells/s", "note"]]

    def add(row: list[str]) -> None:  # kept for the table, and printed now: a run stopped at a limit still shows it
        rows.append(row)
        print("| " + " | ".join(row) + " |", flush=True)

    print(f"device: {device()}", flush=True)
    t0 = time.perf_counter()
    ray.init(address="local", num_cpus=len(os.sched_getaffinity(0)), include_dashboard=False, logging_level="ERROR",
             log_to_driver=False)
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    start = time.perf_counter() - t0
    add(["ray.init (local)", "-", f"{start:.2f}", "-", "start-up of the local Ray"])
    address = ray.get_runtime_context().gcs_address  # this local Ray named as a cluster: Ray even at 1 worker
    one, _ = grid_seconds(1, 0.0, GridConfig(address=address, workers=1))
    add(["1 empty cell, 1 worker", "1", f"{one:.2f}", "-", "a worker's start (its process) + one cell"])
    n = 4 * args.cells
    wall, per = grid_seconds(n, 0.0, GridConfig(address=address, workers=1))
    add([f"{n} empty cells, 1 worker", str(n), f"{wall:.2f}", f"{1 / per:.0f}",
         f"overhead per cell {per * 1e3:.1f} ms (first to last cell done)"])
    here, _ = grid_seconds(args.cells, args.cell_s, GridConfig(workers=1))
    add([f"busy cells ({args.cell_s:g} s), this process", str(args.cells), f"{here:.2f}",
         f"{args.cells / here:.2f}", "no Ray"])
    for name, grid in (("1 local Ray worker", GridConfig(address=address, workers=1)),
                       ("2 local Ray workers", GridConfig(workers=2))):  # 2: pinned to a core each
        add(busy_row(name, args, grid, here))
    ray.shutdown()
    if not args.tiny:
        from ray.cluster_utils import Cluster

        cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
        for _ in range(2):
            cluster.add_node(num_cpus=1)
        ray.init(address=cluster.address, logging_level="ERROR", log_to_driver=False)
        ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
        add(busy_row("2-node cluster (1 CPU each, simulated)", args, GridConfig(address=cluster.address), here))
        ray.shutdown()
        cluster.shutdown()
    if args.eval_plan:
        try:
            eval_plan_rows(args.tasks, args.gpus_per_cell, add)
        except UserError as e:  # e.g. --gpus-per-cell where Ray sees no GPU
            ap.error(str(e))
    print(markdown_table(rows))


EVAL_PLAN_TASKS = ("reach", "door-close", "drawer-close", "button-press")


def eval_plan_rows(tasks: int, gpus_per_cell: float, add: Callable[[list[str]], None]) -> None:
    """eval-plan's tiny grid on ``tasks`` tasks (2 cells each) in this process and on Ray: 2 local
    workers, or with ``gpus_per_cell`` (e.g. 0.5 on one card) 1 worker of a whole card and
    2 workers of that share each."""
    import dataclasses
    import pathlib

    import ray

    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tests"))
    from test_grid import tiny_eval_plan

    from a2a_jax.eval.plan_success import evaluate

    grids = [("this process", GridConfig(workers=1))]
    if gpus_per_cell:
        grids += [("1 Ray worker, 1 GPU", GridConfig(workers=1, gpus_per_cell=1)),
                  (f"2 Ray workers, {gpus_per_cell:g} GPU each", GridConfig(workers=2, gpus_per_cell=gpus_per_cell))]
    else:
        grids += [("2 local Ray workers", GridConfig(workers=2))]
    with tempfile.TemporaryDirectory() as root:
        cfg = dataclasses.replace(tiny_eval_plan(pathlib.Path(root)), tasks=EVAL_PLAN_TASKS[:tasks])
        cells = len(cfg.methods) * len(cfg.tasks)
        for i, (name, grid) in enumerate(grids):
            t0 = time.perf_counter()
            evaluate(dataclasses.replace(cfg, ray=grid, out_dir=f"{root}/{i}"), log=lambda s: None)
            s = time.perf_counter() - t0
            add([f"eval-plan tiny grid, {name}", str(cells), f"{s:.2f}", f"{cells / s:.2f}",
                 "compiles included" + (", Ray start-up included" if i else "")])
            ray.shutdown()


if __name__ == "__main__":
    main()
