"""The policy-supervision tables (paper: MetaWorld success rates, DMC episode returns) from the
final evaluations of ``a2a supervise`` runs, one result ``{"task", "seed", "method",
"success_rate", "return", ...}`` per (task, method, seed). The spread is the one convention of
:mod:`a2a_jax.eval.plan_tables`: mean ± sample std over seeds. ``a2a supervise`` (runs of
:mod:`a2a_jax.rl.supervise`, then this table) enters here."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from a2a_jax.composition import MODE_TABLE
from a2a_jax.envs.names import parse_task
from a2a_jax.eval.plan_tables import mean_std_cell, sample_std
from a2a_jax.tables import markdown_table

METHOD_NAMES = {"ground_truth": "Ground-Truth Reward", **{m.name: m.label for m in MODE_TABLE}}


def _cell(values: Sequence[float]) -> str:
    return mean_std_cell(float(np.mean(values)), sample_std(values)) if values else "-"


def results_table(results: Sequence[dict]) -> str:
    """The paper's layout. MetaWorld: rows = methods, columns = tasks + Overall (success %,
    mean ± sample std over seeds). DMC: rows = tasks, columns = methods (episode return)."""
    methods = list(dict.fromkeys(r["method"] for r in results))
    tasks = list(dict.fromkeys(r["task"] for r in results))
    cell = lambda m, t, key: [r[key] for r in results if r["method"] == m and r["task"] == t]
    if all(parse_task(t).suite == "dmc" for t in tasks):
        rows = [["Episode Return"] + [METHOD_NAMES.get(m, m) for m in methods]]
        rows += [[t] + [_cell(cell(m, t, "return")) for m in methods] for t in tasks]
        return markdown_table(rows)
    rows = [["Success Rate (%) w/"] + tasks + ["Overall"]]
    for m in methods:
        means = [np.mean(cell(m, t, "success_rate")) for t in tasks if cell(m, t, "success_rate")]
        rows.append([METHOD_NAMES.get(m, m)] + [_cell(cell(m, t, "success_rate")) for t in tasks]
                    + [f"{np.mean(means):.1f}"])
    return markdown_table(rows)
