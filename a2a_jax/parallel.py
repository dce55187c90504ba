"""Spreading batched work over the devices of a host (and several hosts) with JAX's own sharding.

One mesh axis, ``"batch"``: environments, clips of a training batch, or candidate trajectories
are split over it, parameters are replicated, and ``jax.jit`` partitions the program (GSPMD):
a gradient's mean over a sharded batch becomes an all-reduce without code of ours. The same
code runs on one device (a mesh of one), on CPU with fake devices
(``XLA_FLAGS=--xla_force_host_platform_device_count=4``) and on N GPUs. Work over
several hosts is a grid of cells on Ray (:mod:`a2a_jax.grid`), each cell on one host's devices.
"""

from __future__ import annotations

import functools
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable, Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

BATCH_AXIS = "batch"


def device_mesh(devices: int = 0) -> Mesh:
    """A 1-D ``("batch",)`` mesh over the first ``devices`` devices (0: all of them)."""
    available = jax.devices()
    n = len(available) if devices == 0 else devices
    if not 1 <= n <= len(available):
        raise ValueError(f"devices={devices}: this process sees {len(available)} device(s) ({available[0].platform})")
    return Mesh(np.asarray(available[:n]), (BATCH_AXIS,))


def batch_sharding(mesh: Mesh, axis: int = 0) -> NamedSharding:
    """Axis ``axis`` (default the leading one) split over the mesh, the rest whole."""
    return NamedSharding(mesh, PartitionSpec(*(None,) * axis, BATCH_AXIS))


def constrain_batch(tree: Any, mesh: Mesh | None, axis: int = 0) -> Any:
    """Inside ``jax.jit``: every leaf's axis ``axis`` split over ``mesh`` (nothing when None)."""
    return tree if mesh is None else jax.lax.with_sharding_constraint(tree, batch_sharding(mesh, axis))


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


# ------------------------------------------------- per-device work JAX cannot trace (torch replicas)


def local_devices(mesh: Mesh) -> list[jax.Device]:
    """The devices of ``mesh`` this process drives, in mesh order (all of them on one host)."""
    return [d for d in mesh.devices.flat if d.process_index == jax.process_index()]


def device_rows(mesh: Mesh, batch: int) -> list[slice]:
    """Rows of a ``batch``-long leading axis held by each of :func:`local_devices` (``batch``
    a multiple of the device count)."""
    check_divisible(batch, mesh)
    index = batch_sharding(mesh).addressable_devices_indices_map((batch,))
    return [index[d][0] for d in local_devices(mesh)]


@functools.cache
def _threads(n: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(n, thread_name_prefix="per_device")


def per_device(fn: Callable[..., Any], mesh: Mesh, *args: Any, concurrent: bool | None = None) -> list[Any]:
    """``[fn(i, *pieces_i) for each local device i]``: every array in ``args`` is split over
    ``mesh`` along its leading axis and ``pieces_i`` are device i's rows (single-device arrays
    on that device). For work JAX cannot trace, e.g. one torch replica per device fed over
    DLPack from the same device. ``concurrent`` (default: on for several accelerators) runs the
    calls in one thread each, so that a call waiting for its device does not hold back the
    others; CPU devices share the host's cores, so there the calls run one after another."""
    args = shard_batch(args, mesh)
    devices = local_devices(mesh)
    pieces = [{s.device: s.data for s in x.addressable_shards} for x in jax.tree.leaves(args)]
    treedef = jax.tree.structure(args)
    calls = [functools.partial(fn, i, *jax.tree.unflatten(treedef, [p[d] for p in pieces])) for i, d in enumerate(devices)]
    if concurrent is None:
        concurrent = len(devices) > 1 and devices[0].platform != "cpu"
    if not concurrent:
        return [call() for call in calls]
    return list(_threads(len(calls)).map(lambda call: call(), calls))


def gather_shards(outputs: Sequence[Any], mesh: Mesh) -> Any:
    """The inverse of :func:`per_device`: per-device pytrees (leading axis = that device's rows,
    in :func:`local_devices` order) -> one pytree of arrays split over ``mesh``."""
    devices, sharding = local_devices(mesh), batch_sharding(mesh)

    def assemble(*pieces):
        pieces = [jax.device_put(p, d) for p, d in zip(pieces, devices)]
        shape = (pieces[0].shape[0] * mesh.devices.size,) + pieces[0].shape[1:]
        return jax.make_array_from_single_device_arrays(shape, sharding, pieces)

    return jax.tree.map(assemble, *outputs)


def map_shards(fn: Callable[..., Any], mesh: Mesh, *args: Any, concurrent: bool | None = None) -> Any:
    """:func:`per_device` then :func:`gather_shards`: ``fn(i, *pieces_i)`` returns device i's rows
    of the result (any device: they are moved to device i), assembled split over ``mesh``."""
    return gather_shards(per_device(fn, mesh, *args, concurrent=concurrent), mesh)
