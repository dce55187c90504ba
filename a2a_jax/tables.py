"""Markdown tables: what benchmarks and evaluation tables print."""

from __future__ import annotations

from typing import Sequence


def markdown_table(rows: Sequence[Sequence[str]]) -> str:
    """``rows[0]`` is the header; every cell is a string. Columns are padded to align."""
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = ["| " + " | ".join(c.ljust(w) for c, w in zip(row, widths)) + " |" for row in rows]
    lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
    return "\n".join(lines)
