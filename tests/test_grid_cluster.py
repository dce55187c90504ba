"""Grids on a simulated Ray cluster (``ray.cluster_utils.Cluster``: a head without CPUs, two
nodes of one CPU each, a fake GPU on one): cells spread over both nodes, cells needing a GPU run
on the node that has it, a node removed mid-grid leaves its cells to the others, and a grid
asking for a resource no node has is refused in one line."""

from __future__ import annotations

import pathlib
import sys
import threading
import time

import pytest

from a2a_jax.errors import UserError
from a2a_jax.grid import Cell, GridConfig, run_grid

ray = pytest.importorskip("ray")


def where(x, started, sleep, nodes=0, *, log):
    """``x * x`` and the node that ran it; first records the node under ``started`` (a folder) and
    with ``nodes`` waits (30 s at most) until cells have started on that many nodes."""
    node = ray.get_runtime_context().get_node_id()
    (pathlib.Path(started) / f"{x}.{node}").write_text(node)
    deadline = time.time() + 30
    while nodes and len({p.read_text() for p in pathlib.Path(started).iterdir()} - {''}) < nodes and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(sleep)
    return {"value": x * x, "node": node}


@pytest.fixture(scope="module")
def cluster():
    from ray.cluster_utils import Cluster

    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    gpu = c.add_node(num_cpus=1, num_gpus=1)
    cpu = c.add_node(num_cpus=1)
    ray.init(address=c.address, logging_level="ERROR", log_to_driver=False)
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield c, gpu, cpu
    ray.shutdown()
    c.shutdown()


def _grid(cells, cfg):
    got = {}
    run_grid(cells, cfg, lambda c, r: got.__setitem__(c.key, r), log=lambda s: None)
    return got


def test_cells_spread_over_both_nodes_and_gpu_cells_land_on_the_gpu_node(cluster, tmp_path):
    c, gpu, cpu = cluster
    cfg = GridConfig(address=c.address)  # workers=0: the cluster's 2 CPUs
    got = _grid([Cell(("cpu", i), where, (i, str(tmp_path), 0.5)) for i in range(6)], cfg)
    assert {k[1]: r["value"] for k, r in got.items()} == {i: i * i for i in range(6)}
    assert {r["node"] for r in got.values()} == {gpu.node_id, cpu.node_id}
    mixed = [Cell(("gpu", i), where, (10 + i, str(tmp_path), 0.2), num_gpus=1) for i in range(3)] + \
            [Cell(("cpu", i), where, (i, str(tmp_path), 0.2)) for i in range(3)]
    got = _grid(mixed, GridConfig(address=c.address, workers=2))
    assert len(got) == 6 and {r["node"] for k, r in got.items() if k[0] == "gpu"} == {gpu.node_id}


def jax_share(log):
    """The node a cell ran on and the JAX memory share its worker got."""
    import os

    return {"node": ray.get_runtime_context().get_node_id(), "share": os.environ.get("XLA_PYTHON_CLIENT_MEM_FRACTION")}


def test_workers_sharing_a_card_each_take_their_fraction_of_jaxs_share(cluster, monkeypatch):
    c, gpu, _ = cluster
    monkeypatch.delenv("XLA_PYTHON_CLIENT_MEM_FRACTION", raising=False)  # the nodes' Ray may hold another value
    halves = [Cell(("half", i), jax_share, num_gpus=0.5, num_cpus=0.5) for i in range(2)]
    got = _grid(halves + [Cell(("whole",), jax_share, num_gpus=1)], GridConfig(address=c.address, workers=2))
    assert {k: r["share"] for k, r in got.items()} == {("half", 0): "0.375", ("half", 1): "0.375", ("whole",): None}
    assert {r["node"] for r in got.values()} == {gpu.node_id}
    monkeypatch.setenv("XLA_PYTHON_CLIENT_MEM_FRACTION", "0.35")  # a torch verb's share (share_accelerator_with_torch)
    got = _grid(halves, GridConfig(address=c.address, workers=2))
    assert {r["share"] for r in got.values()} == {"0.175"}


def test_a_grid_needing_a_resource_no_node_has_is_refused(cluster):
    c, _, _ = cluster
    with pytest.raises(UserError, match=r"cell 'big' needs 1 CPU\(s\) and 2 GPU\(s\) on one node; no node"):
        _grid([Cell(("big",), where, (1, "", 0.0), num_gpus=2)], GridConfig(address=c.address))


def test_a_node_removed_mid_grid_leaves_its_cells_to_the_others(cluster, tmp_path):
    c, gpu, cpu = cluster
    extra = c.add_node(num_cpus=1)
    started = tmp_path / "started"
    started.mkdir()

    def remove_once_busy():  # the extra node goes while it runs a cell
        while not any(p.read_text() == extra.node_id for p in started.iterdir()):
            time.sleep(0.05)
        c.remove_node(extra, allow_graceful=False)

    remover = threading.Thread(target=remove_once_busy, daemon=True)
    remover.start()
    got = _grid([Cell(("cpu", i), where, (i, str(started), 1.0, 3)) for i in range(8)],  # each node busy at once
                GridConfig(address=c.address, workers=3))
    remover.join(timeout=60)
    assert not remover.is_alive()
    assert {k[1]: r["value"] for k, r in got.items()} == {i: i * i for i in range(8)}
    ran_there = [k for k, r in got.items() if r["node"] == extra.node_id]
    started_there = [p.name for p in started.iterdir() if p.read_text() == extra.node_id]
    assert len(started_there) > len(ran_there)  # a cell started there finished elsewhere
