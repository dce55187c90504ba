"""Timing shared by the benchmarks (each script runs with ``bench/`` first on ``sys.path``)."""

from __future__ import annotations

import time
from typing import Any, Callable

import jax


def seconds_per_call(fn: Callable[[], Any], repeats: int, sync: Callable[[], None] = lambda: None,
                     best: bool = False, warmup: bool = True) -> float:
    """Seconds per call of ``fn`` after one warm-up call (``warmup=False``: the caller made it).
    JAX results are blocked on, and ``sync`` (a device's queue, e.g. ``torch.cuda.synchronize``)
    is called before each clock read.

    ``best=False``: the mean of ``repeats`` back-to-back calls (an accelerator's queue stays
    full). ``best=True``: the fastest of ``repeats`` calls timed one by one, for a shared CPU
    whose load moves between calls (the minimum is the least disturbed)."""
    if warmup:
        jax.block_until_ready(fn())
        sync()
    if best:
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(fn())
            sync()
            times.append(time.perf_counter() - t0)
        return min(times)
    t0 = time.perf_counter()
    for _ in range(repeats):
        out = fn()
    jax.block_until_ready(out)
    sync()
    return (time.perf_counter() - t0) / repeats
