"""Spreading batched work over the devices of a host (and several hosts) with JAX's own sharding.

One mesh axis, ``"batch"``: environments, clips of a training batch, or candidate trajectories
are split over it, parameters are replicated, and ``jax.jit`` partitions the program (GSPMD):
a gradient's mean over a sharded batch becomes an all-reduce without code of ours. The same
code runs on one device (a mesh of one), on CPU with fake devices
(``XLA_FLAGS=--xla_force_host_platform_device_count=4``) and on N GPUs. Several hosts:
call :func:`initialize_distributed` first; ``jax.devices()`` then spans every host.
"""

from __future__ import annotations

import os
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

BATCH_AXIS = "batch"


def initialize_distributed() -> bool:
    """``jax.distributed.initialize()`` when a multi-host launch is configured (JAX's own
    variables ``JAX_COORDINATOR_ADDRESS``, ``JAX_NUM_PROCESSES``, ``JAX_PROCESS_ID``, or a
    cluster JAX detects, e.g. SLURM); returns whether it did. Call before any other JAX work."""
    if not (os.environ.get("JAX_COORDINATOR_ADDRESS") or os.environ.get("SLURM_JOB_ID")):
        return False
    jax.distributed.initialize()
    return True


def device_mesh(devices: int = 0) -> Mesh:
    """A 1-D ``("batch",)`` mesh over the first ``devices`` devices (0: all of them)."""
    available = jax.devices()
    n = len(available) if devices == 0 else devices
    if not 1 <= n <= len(available):
        raise ValueError(f"devices={devices}: this process sees {len(available)} device(s) ({available[0].platform})")
    return Mesh(np.asarray(available[:n]), (BATCH_AXIS,))


def batch_sharding(mesh: Mesh) -> NamedSharding:
    """Leading axis split over the mesh, the rest whole."""
    return NamedSharding(mesh, PartitionSpec(BATCH_AXIS))


def replicated(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, PartitionSpec())


def check_divisible(batch: int, mesh: Mesh, what: str = "batch") -> None:
    n = mesh.devices.size
    if batch % n:
        raise ValueError(f"{what} of {batch} does not split over {n} devices; use a multiple of {n}")


def shard_batch(tree: Any, mesh: Mesh) -> Any:
    """Puts every leaf with its leading (batch) axis split over ``mesh``; all leaves must share
    that axis's size, a multiple of the device count."""
    leaves = jax.tree.leaves(tree)
    sizes = {np.shape(x)[0] for x in leaves}
    if len(sizes) != 1:
        raise ValueError(f"leaves disagree on the batch axis: sizes {sorted(sizes)}")
    check_divisible(sizes.pop(), mesh)
    return jax.device_put(tree, batch_sharding(mesh))


def replicate(tree: Any, mesh: Mesh) -> Any:
    """Puts a full copy of every leaf on every device of ``mesh``."""
    return jax.device_put(tree, replicated(mesh))
