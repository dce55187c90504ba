import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def _pin_xdist_worker() -> None:
    """Under ``pytest -n N``: pin this worker to its share of the cores before JAX starts, and with
    one core turn XLA's Eigen threads off, as the quickstart's workers do (a2a_jax.grid)."""
    name, count = os.environ.get("PYTEST_XDIST_WORKER"), os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if not name or not count:
        return
    from a2a_jax.grid import single_thread_xla_flags, worker_cores

    cores = worker_cores(int(count))[int(name.removeprefix("gw")) % int(count)]
    os.sched_setaffinity(0, cores)
    if len(cores) == 1:
        os.environ["XLA_FLAGS"] = single_thread_xla_flags(os.environ.get("XLA_FLAGS"))


_pin_xdist_worker()

import pytest  # noqa: E402

import a2a_jax  # noqa: E402

a2a_jax.setup()  # MUJOCO_GL, XLA CPU flags and the compile cache, before JAX starts


def pytest_xdist_auto_num_workers(config) -> int:
    """``-n auto``: one worker per core, at most 2 (a worker peaks near 10 GB)."""
    return max(1, min(len(os.sched_getaffinity(0)), 2))


@pytest.fixture
def kill_collect(monkeypatch):
    """``kill_collect(at=2, half_written=False)``: the next collection dies (KeyboardInterrupt, as a
    kill) when it writes its ``at``-th shard; ``half_written`` first leaves part of that shard in its
    temp file, as a kill mid-write would. ``monkeypatch.undo()`` disarms it."""
    from a2a_jax.data import format as fmt

    def arm(at: int = 2, half_written: bool = False) -> None:
        writes = []

        def write_npz(path, arrays, compress):
            writes.append(path)
            if len(writes) == at:
                if half_written:
                    with fmt.atomic_file(path) as f:
                        f.write(b"half a shard")
                        raise KeyboardInterrupt
                raise KeyboardInterrupt
            fmt.write_npz(path, arrays, compress)

        monkeypatch.setattr("a2a_jax.data.collect.write_npz", write_npz)

    return arm


@pytest.fixture(scope="module")
def local_ray(request):
    """One local Ray of 2 CPUs for a test file's grids (a2a_jax.grid joins it); the file's own
    functions go to the workers by value (they cannot import a test file)."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    ray.cloudpickle.register_pickle_by_value(request.module)
    yield
    ray.shutdown()


@pytest.fixture(autouse=True, scope="module")
def release_compiled_programs():
    """After each test module, drop JAX's in-memory compiled programs (a later module recompiles or
    reads the on-disk compile cache): the whole suite in one process otherwise held ~20 GB at its peak."""
    yield
    import gc

    import jax

    jax.clear_caches()
    gc.collect()
