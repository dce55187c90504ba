"""The visual-planning tables (paper: "Visual Planning on MetaWorld" and its step counts) from
per-rollout results, and their files.

A result row is one rollout: ``{"method", "task", "seen", "seed", "rollout", "success" (bool),
"steps" (1-based env step of first success, or -1)}``. Rows of separate runs merge: the newest
row of each (method, task, seed, rollout) wins.

Aggregation, as the paper: per seed, success % over its rollouts; per task, mean ± std over
seeds (sample std, ddof = 1: five seeds of three rollouts give the paper's 14.9 / 29.8 / 18.3);
overall, the mean of the task means; step count, the mean first-success step over every
successful rollout of the task ("-" when none).
"""

from __future__ import annotations

import csv
import json
import math
import pathlib
from typing import Iterable, Sequence

import numpy as np

from a2a_jax.run_folder import atomic_write_text
from a2a_jax.tables import markdown_table

ROW_KEYS = ("method", "task", "seen", "seed", "rollout", "success", "steps")


def merge_rows(*row_lists: Iterable[dict]) -> list[dict]:
    """Rows of several runs, later lists overriding earlier ones per (method, task, seed, rollout)."""
    merged: dict[tuple, dict] = {}
    for rows in row_lists:
        for r in rows:
            missing = [k for k in ROW_KEYS if k not in r]
            if missing:
                raise ValueError(f"result row {r} lacks {missing}")
            merged[(r["method"], r["task"], int(r["seed"]), int(r["rollout"]))] = r
    return list(merged.values())


def grid_order(rows: Sequence[dict], methods: Sequence[str], tasks: Sequence[str]) -> list[dict]:
    """``rows`` in a grid's table order (its methods, then its tasks), whichever cell ended first;
    rows of other methods or tasks (merged runs) first, as they were."""
    m, t = {name: i for i, name in enumerate(methods)}, {name: i for i, name in enumerate(tasks)}
    return sorted(rows, key=lambda r: (m.get(r["method"], -1), t.get(r["task"], -1)))


def read_rows(path: str | pathlib.Path) -> list[dict]:
    """Rows of a ``results.jsonl`` (missing file: none)."""
    path = pathlib.Path(path)
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def write_rows(path: str | pathlib.Path, rows: Sequence[dict]) -> None:
    atomic_write_text(path, "".join(json.dumps({k: r[k] for k in ROW_KEYS}) + "\n" for r in rows))


def sample_std(values: Sequence[float]) -> float | None:
    """The spread of every results table: sample std over seeds (ddof = 1); None for one seed."""
    return float(np.std(values, ddof=1)) if len(values) > 1 else None


def mean_std_cell(mean: float, std: float | None, fmt: str = ".1f") -> str:
    """``"m ± s"`` in format ``fmt`` (the std without its sign flag), or ``"m"`` when there is one seed."""
    return f"{mean:{fmt}} ± {std:{fmt.lstrip('+')}}" if std is not None else f"{mean:{fmt}}"


def aggregate(rows: Sequence[dict]) -> dict:
    """``{"methods": [...], "tasks": [...], "cells": {method: {task: cell}}, "overall": {method: %}}``;
    a cell holds ``mean``, ``std`` (None for one seed), ``seeds``, ``per_seed`` (seed -> %),
    ``rollouts``, ``successes``, ``steps_mean`` (None when no success), ``seen``."""
    methods = list(dict.fromkeys(r["method"] for r in rows))
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    cells: dict[str, dict[str, dict]] = {m: {} for m in methods}
    for m in methods:
        for t in tasks:
            mine = [r for r in rows if r["method"] == m and r["task"] == t]
            if not mine:
                continue
            seeds = sorted({int(r["seed"]) for r in mine})
            per_seed = {s: 100.0 * float(np.mean([bool(r["success"]) for r in mine if int(r["seed"]) == s]))
                        for s in seeds}
            steps = [int(r["steps"]) for r in mine if r["success"]]
            cells[m][t] = {"mean": float(np.mean(list(per_seed.values()))), "std": sample_std(list(per_seed.values())),
                           "seeds": len(seeds), "per_seed": per_seed, "rollouts": len(mine),
                           "successes": len(steps), "steps_mean": float(np.mean(steps)) if steps else None,
                           "seen": bool(mine[0]["seen"])}
    overall = {m: float(np.mean([c["mean"] for c in cells[m].values()])) for m in methods if cells[m]}
    return {"methods": methods, "tasks": tasks, "cells": cells, "overall": overall}


def _task_header(table: dict, t: str) -> str:
    seen = any(table["cells"][m].get(t, {}).get("seen") for m in table["methods"])
    return t + ("*" if seen else "")


def markdown(table: dict) -> str:
    """Two markdown tables in the paper's layout: success % (mean ± std) and step counts."""
    tasks, methods = table["tasks"], table["methods"]
    head = ["success % w/"] + [_task_header(table, t) for t in tasks] + ["overall"]
    rows = [head]
    for m in methods:
        cells = []
        for t in tasks:
            c = table["cells"][m].get(t)
            cells.append("n/a" if c is None else mean_std_cell(c["mean"], c["std"]))
        rows.append([m] + cells + [f"{table['overall'][m]:.1f}" if m in table["overall"] else "n/a"])
    steps = [["step count w/"] + [_task_header(table, t) for t in tasks]]
    for m in methods:
        steps.append([m] + [("n/a" if (c := table["cells"][m].get(t)) is None else
                             "-" if c["steps_mean"] is None else f"{c['steps_mean']:.1f}") for t in tasks])
    n = {c["seeds"] for m in methods for c in table["cells"][m].values()}
    note = (f"Success rate (%) over {'/'.join(map(str, sorted(n)))} seed(s) (mean ± sample std over seeds), "
            "* = task seen during adaptation; step counts average the successful rollouts ('-': none).")
    return "\n\n".join([markdown_table(rows), markdown_table(steps), note])


def write_tables(table: dict, out_dir: str | pathlib.Path, log=print) -> dict[str, pathlib.Path]:
    """``table.json``, ``table.csv`` (one row per method x task), ``table.md`` and, when
    matplotlib is installed, ``table.png`` (bars with std whiskers) under ``out_dir``."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "table.json", "csv": out / "table.csv", "md": out / "table.md"}
    paths["json"].write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")
    with open(paths["csv"], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "task", "seen", "success_mean", "success_std", "seeds", "rollouts", "successes",
                    "steps_mean"])
        for m in table["methods"]:
            for t, c in table["cells"][m].items():
                w.writerow([m, t, c["seen"], f"{c['mean']:.4f}", "" if c["std"] is None else f"{c['std']:.4f}",
                            c["seeds"], c["rollouts"], c["successes"],
                            "" if c["steps_mean"] is None else f"{c['steps_mean']:.2f}"])
            w.writerow([m, "overall", "", f"{table['overall'][m]:.4f}", "", "", "", "", ""])
    paths["md"].write_text(markdown(table) + "\n")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log("[eval-plan] matplotlib is not installed: no table.png (pip install matplotlib for the plot)")
        return paths
    tasks, methods = table["tasks"], table["methods"]
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(tasks) * max(1, len(methods)) / 2), 3.5))
    width = 0.8 / max(1, len(methods))
    for i, m in enumerate(methods):
        cells = [table["cells"][m].get(t) for t in tasks]
        ax.bar(np.arange(len(tasks)) + i * width, [c["mean"] if c else math.nan for c in cells], width,
               yerr=[(c["std"] or 0.0) if c else 0.0 for c in cells], label=m, capsize=2)
    ax.set_xticks(np.arange(len(tasks)) + 0.4 - width / 2, [_task_header(table, t) for t in tasks], rotation=30)
    ax.set_ylabel("success %")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7)
    fig.tight_layout()
    paths["png"] = out / "table.png"
    fig.savefig(paths["png"], dpi=120)
    plt.close(fig)
    return paths
