"""The paper's tables at their own size: a few units of each table through its own verb, seconds per
unit, and the GPU-hours of the whole table projected from them.

    python bench/paper_tables.py                        # tiny stand-ins (CPU smoke), every table
    python bench/paper_tables.py --size paper           # GPU: the public configs, bf16 stacks, 64^2 latents
    python bench/paper_tables.py --size paper --tables planning_metaworld,fvd_continued --units 1,2

It builds the working folder a user has (``ports.public_layout``: random-weight checkpoints in the
public layout, the runs the configs name), then runs each ``configs/paper/<table>`` through
``a2a <verb>`` (in this process) with ``ports.public_layout.table_overrides(family, size, k)`` at
two unit counts k1 < k2 and the table's first task, after one untimed run at k1 (the compiles):
seconds per unit = (t(k2) - t(k1)) / (k2 - k1) (model loading cancels); the projection is units in the whole table x seconds per
unit, with the count of units shown:

* planning: a unit is one batched plan of every method over the table's seeds x rollouts envs;
  the table has tasks x max_steps of them (an upper bound: episodes end at success);
* supervision: 8 agent steps of one run (TADPoLe rewards of the table's mode, 8 TD-MPC updates);
  a run has train_steps / 8, the table tasks x seeds x 6 modes runs;
* fvd: two videos per method and set; a set has videos / 2, the table 2 sets;
* discrimination: one (context, stride, noise) setting once; the grid has contexts x strides x
  noise levels x repeats settings per mode and task.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import pathlib
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import a2a_jax  # noqa: E402
from a2a_jax import share_accelerator_with_torch  # noqa: E402

share_accelerator_with_torch()  # before JAX starts: torch shares the GPU

from a2a_jax.config import CONFIG_DIR  # noqa: E402
from a2a_jax.tables import markdown_table  # noqa: E402

MODES_PER_SUPERVISION_TABLE = 6  # vanilla, indomain, finetune / dreambooth, pa, ipa (+ ground truth)


def table_config(table: str):
    """The dataclass config of ``configs/paper/<table>`` (its verb's)."""
    from a2a_jax.config import load_config
    from a2a_jax.eval.plan_success import EvalPlanConfig
    from a2a_jax.eval.video_quality import FvdConfig
    from a2a_jax.rewards.discriminate import DiscriminateConfig
    from a2a_jax.rl.supervise import SuperviseConfig

    cls = {"planning": EvalPlanConfig, "supervision": SuperviseConfig, "fvd": FvdConfig,
           "discrimination": DiscriminateConfig}[table.split("_")[0]]
    return load_config(cls, f"paper/{table}")


def table_units(table: str, cfg) -> tuple[int, str]:
    """(units in the whole table, how they were counted)."""
    family = table.split("_")[0]
    if family == "planning":
        return len(cfg.tasks) * cfg.max_steps, f"{len(cfg.tasks)} tasks x {cfg.max_steps} plans"
    if family == "supervision":
        runs = len(cfg.tasks) * len(cfg.seeds) * MODES_PER_SUPERVISION_TABLE
        return runs * cfg.train_steps // 8, f"{runs} runs x {cfg.train_steps:,} / 8 steps"
    if family == "fvd":
        return 2 * (cfg.videos // 2), f"2 sets x {cfg.videos} / 2 videos"
    n = len(cfg.context_windows) * len(cfg.strides) * len(cfg.noise_levels) * cfg.repeats
    return n, f"{n} settings (one mode, one task)"


def run_table(table: str, cfg, size: str, units: int, out: pathlib.Path) -> float:
    """Wall seconds of ``a2a <verb> config=paper/<table>`` (loaded as ``cfg``) at ``units`` units;
    raises on failure."""
    from a2a_jax import cli
    from ports.public_layout import VERBS, table_overrides

    family = table.split("_")[0]
    task = [f"tasks=[{cfg.tasks[0]}]"] if hasattr(cfg, "tasks") else []
    where = f"out={out / 'grid.md'}" if family == "discrimination" else f"out_dir={out}"
    t0 = time.perf_counter()
    rc = cli.run([VERBS[family], f"config=paper/{table}", *table_overrides(family, size, units), *task, where])
    if rc:
        raise RuntimeError(f"{table} at {units} units exited {rc}")
    return time.perf_counter() - t0


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    tables = sorted(p.stem for p in (CONFIG_DIR / "paper").glob("*.yaml"))
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", default="tiny", choices=("tiny", "paper"))
    p.add_argument("--root", default="", help="working folder (default: a new temporary one)")
    p.add_argument("--tables", default=",".join(tables), help="comma-separated tables of configs/paper/")
    p.add_argument("--units", default="1,2", help="the two unit counts k1,k2")
    args = p.parse_args()
    k1, k2 = (int(k) for k in args.units.split(","))
    unknown = sorted(set(args.tables.split(",")) - set(tables))
    if unknown or not 0 < k1 < k2:
        p.error(f"unknown tables {unknown} (known: {tables})" if unknown else "--units must be k1,k2 with 0 < k1 < k2")

    import jax
    import torch

    from ports.public_layout import build_public_layout

    torch.set_num_threads(os.cpu_count() if torch.cuda.is_available() else 1)
    root = pathlib.Path(args.root or tempfile.mkdtemp(prefix="a2a_paper_"))
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    t0 = time.perf_counter()
    with device if args.size == "paper" else contextlib.nullcontext():
        build_public_layout(root, size=args.size)
    print(f"layout ({args.size}) built in {time.perf_counter() - t0:.0f} s under {root}", flush=True)
    os.chdir(root)
    rows = []
    for table in args.tables.split(","):
        cfg = table_config(table)
        try:
            cold, t1, t2 = (run_table(table, cfg, args.size, k, root / "out" / f"{table}_{i}_{k}")
                            for i, k in enumerate((k1, k1, k2)))
        except Exception as e:  # a table that fails is a row, not the end of the benchmark
            rows.append([table, "-", "-", "-", "-", f"failed: {str(e).splitlines()[0][:80]}", "-"])
            continue
        per_unit = max(t2 - t1, 0.0) / (k2 - k1)
        units, how = table_units(table, cfg)
        rows.append([table, f"{cold:.1f}", f"{t1:.1f}", f"{t2:.1f}", f"{per_unit:.2f}", how,
                     f"{units * per_unit / 3600:.1f}"])
    names = torch.cuda.get_device_name() if torch.cuda.is_available() else f"CPU ({os.cpu_count()} cores)"
    print(f"\nsize {args.size}; torch device: {names}; JAX: {jax.devices()[0].device_kind}")
    print(markdown_table([["table", f"first run s ({k1} units)", f"s at {k1} units", f"s at {k2} units", "s per unit", "units in the table",
                           "projected h"], *rows]))


if __name__ == "__main__":
    main()
