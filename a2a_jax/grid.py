"""Grids of independent cells (eval-plan's (method, task), the quickstart's stages and cells) over
Ray: one laptop, one multi-GPU host or a cluster, with the same command (docs/cluster.md).

A :class:`Cell` names a module-level function (Ray serializes it to the worker), its arguments,
its key (eval-plan's ``(method, task)``: unique in its grid, what logs call it), the cells it waits for and a
``group``: cells of one group go to the worker that ran the group last, which still holds its
loaded models and compiled functions (a worker is a Ray actor, one process that runs many cells;
the cell functions' module-level :class:`CellCache` values live on in it). Each worker asks Ray
for a cell's ``num_cpus`` / ``num_gpus``; a cell needing a GPU runs only where Ray has one.

One writer: results come back to the caller's ``on_done`` in the driver (this process), which
alone appends rows and marks cells done, once per key. A worker that dies mid-cell (killed, its
node lost) costs that cell a retry (``max_retries``) on a fresh worker or another one. A cell's
:class:`~a2a_jax.errors.UserError` stops the grid with that one line; what finished cells wrote
stays (the callers' resume rules pick up from it). Any other failure names the cell in one line
and the grid runs what does not depend on it, then raises.

Ray is local by default (``ray.init`` on this machine's cores, dashboard and usage stats off),
a cluster with ``ray.address=`` or ``RAY_ADDRESS``. With one worker and no cluster every cell runs
in this process, in order, and Ray is not started. On a local Ray each worker is pinned to its
share of the cores (one core: XLA's Eigen threads off too): on a 2-core CPU two single-threaded
workers do about twice the work of one (docs/miniature.md).
"""

from __future__ import annotations

import dataclasses
import logging
import os
from typing import Any, Callable, Sequence

from a2a_jax.config import setting
from a2a_jax.errors import UserError


@dataclasses.dataclass(frozen=True)
class GridConfig:
    address: str = ""  # a Ray cluster (ray start --head prints it; "auto": the one on this node); "": RAY_ADDRESS, else a local Ray
    # cells run at once; 0: one per GPU with gpus_per_cell > 0, else a CPU's cores up to 4 (a cluster: its CPUs), and on
    # a lone accelerator 1; 1 (and no cluster): every cell in this process, Ray not started
    workers: int = setting(0, min=0)
    num_cpus: int = setting(0, min=0)  # CPUs of the local Ray (0: this machine's cores)
    cpus_per_cell: float = setting(1.0, min=0)  # Ray's num_cpus of a worker
    gpus_per_cell: float = setting(0.0, min=0)  # Ray's num_gpus of a worker (a fraction shares a card)
    max_retries: int = setting(3, min=0)  # runs again of a cell whose worker died (SIGKILL, node lost)


@dataclasses.dataclass(frozen=True)
class Cell:
    key: tuple  # unique in the grid, e.g. eval-plan's (method, task)
    fn: Callable[..., Any]  # module-level: fn(*args, log=line_sink) -> a result Ray can serialize
    args: tuple = ()
    after: tuple[tuple, ...] = ()  # keys of cells that must finish first (keys not in the grid count as done)
    group: str = ""  # cells sharing loaded models / compiles: kept on one worker where possible
    num_cpus: float | None = None  # None: the grid's cpus_per_cell
    num_gpus: float | None = None  # None: the grid's gpus_per_cell

    @property
    def name(self) -> str:
        return " ".join(map(str, self.key))


class CellCache:
    """One value this process keeps across its cells (a worker's loaded models, compiled functions):
    ``get(key, make)`` is the value made for ``key``, made anew when the key changes (the last value
    dropped first, so its memory goes before the next loads); ``clear()`` once the grid is done."""

    def __init__(self):
        self._kept: tuple | None = None  # (key, value)

    def get(self, key, make: Callable[[], Any]):
        if self._kept is None or self._kept[0] != key:
            self._kept = None
            self._kept = (key, make())
        return self._kept[1]

    def clear(self) -> None:
        self._kept = None


SINGLE_THREAD_FLAGS = "--xla_cpu_multi_thread_eigen=false"  # XLA_FLAGS of a worker with one core


# what a worker takes of the driver's environment, set or unset as there (a verb's share_accelerator_with_torch sets
# them before JAX starts)
WORKER_ENV = ("XLA_PYTHON_CLIENT_PREALLOCATE", "XLA_PYTHON_CLIENT_MEM_FRACTION")


JAX_DEFAULT_MEM_FRACTION = 0.75  # what JAX preallocates of a card when nothing says otherwise


def accelerator_share_env(env: dict[str, str], num_gpus: float) -> dict[str, str]:
    """``env`` for a worker holding ``num_gpus`` of a card: with a fraction (0 < g < 1) JAX takes
    g of the share it would take alone (``XLA_PYTHON_CLIENT_MEM_FRACTION``, else JAX's 0.75), so
    workers sharing a card do not each preallocate 75% of it."""
    if not 0 < num_gpus < 1:
        return env
    alone = float(env.get("XLA_PYTHON_CLIENT_MEM_FRACTION", JAX_DEFAULT_MEM_FRACTION))
    return {**env, "XLA_PYTHON_CLIENT_MEM_FRACTION": f"{alone * num_gpus:.4g}"}


def single_thread_xla_flags(flags: str | None) -> str:
    """``flags`` (an XLA_FLAGS value, or None) with XLA's Eigen threads turned off."""
    return f"{flags or ''} {SINGLE_THREAD_FLAGS}".strip()


def worker_cores(workers: int) -> list[list[int]]:
    """The CPU cores of each worker: this process's cores split into ``workers`` contiguous shares
    (XLA sizes its thread pool to the cores a process may run on)."""
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < workers:
        return [[cores[i % len(cores)]] for i in range(workers)]
    share = len(cores) // workers
    return [cores[i * share:(i + 1) * share] for i in range(workers)]


def cluster_address(cfg: GridConfig) -> str:
    """The Ray cluster the grid runs on: ``cfg.address``, else ``RAY_ADDRESS``; "" = a local Ray."""
    return cfg.address or os.environ.get("RAY_ADDRESS", "")


def in_process(cfg: GridConfig) -> bool:
    """Whether the grid runs here, in order: one worker (or 0 on an accelerator) and no cluster."""
    if cluster_address(cfg) or cfg.gpus_per_cell > 0:
        return False
    if cfg.workers == 0:
        import jax

        return jax.default_backend() != "cpu" or len(os.sched_getaffinity(0)) == 1
    return cfg.workers == 1


def connect(cfg: GridConfig) -> bool:
    """Ray started or joined (already running in this process: used as is); True when started here."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # read when ray is imported
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")  # every worker's lines, not "[repeated 2x]"
    import ray

    if ray.is_initialized():
        return False
    address = cluster_address(cfg)
    quiet = dict(logging_level=logging.ERROR, log_to_driver=True, configure_logging=True)
    if address:
        try:
            ray.init(address=address, **quiet)
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise UserError(f"ray.address={address}: no Ray cluster to join ({str(e).splitlines()[0][:160]}); start "
                            "one (ray start --head) or drop ray.address / RAY_ADDRESS for a local Ray") from None
    else:
        ray.init(address="local", num_cpus=cfg.num_cpus or len(os.sched_getaffinity(0)), include_dashboard=False,
                 **quiet)
    return True


def auto_workers(cfg: GridConfig, cells: int) -> int:
    """Workers of a Ray grid of ``cells`` cells (``cfg.workers``, or for 0 what the cluster holds)."""
    import ray

    if cfg.workers:
        return min(cfg.workers, cells)
    total = ray.cluster_resources()
    if cfg.gpus_per_cell > 0:
        n = int(total.get("GPU", 0) // cfg.gpus_per_cell)
    elif cluster_address(cfg):
        n = int(total.get("CPU", 1) // max(cfg.cpus_per_cell, 1e-9))
    else:
        n = min(len(os.sched_getaffinity(0)), 4)
    return max(1, min(n, cells))


class _Worker:
    """A Ray actor running cells; its process keeps the cell functions' caches (loaded models)."""

    def __init__(self, cores: list[int], env: dict[str, str]):
        if cores:  # before JAX starts its CPU backend in this process
            os.sched_setaffinity(0, cores)
        for key in WORKER_ENV:  # the driver's JAX memory settings, not what the node's Ray was started with
            os.environ.pop(key, None)
        os.environ.update(env)
        from a2a_jax.runtime import setup

        setup()  # as the driver's process: XLA flags, compile cache, MUJOCO_GL

    def where(self) -> dict:
        import ray

        return {"node": ray.get_runtime_context().get_node_id(), "pid": os.getpid()}

    def run(self, fn, args):
        return fn(*args, log=lambda line: print(line, flush=True))


@dataclasses.dataclass
class _Slot:
    handle: Any
    spec: tuple[float, float]  # (num_cpus, num_gpus)
    cores: list[int]
    ready: bool = False
    group: str = ""
    cell: Cell | None = None


def _spec(cell: Cell, cfg: GridConfig) -> tuple[float, float]:
    return (cfg.cpus_per_cell if cell.num_cpus is None else cell.num_cpus,
            cfg.gpus_per_cell if cell.num_gpus is None else cell.num_gpus)


def _pick(ready: list[Cell], last: str, held: set[str]) -> Cell:
    """A worker's next cell: one of the group it ran last, else of a group no worker holds, else any."""
    return next((c for c in ready if c.group and c.group == last), None) or \
        next((c for c in ready if c.group not in held), ready[0])


def _check_feasible(cells: Sequence[Cell], cfg: GridConfig) -> None:
    import ray

    nodes = [n["Resources"] for n in ray.nodes() if n["Alive"]]
    for cell in cells:
        cpus, gpus = _spec(cell, cfg)
        if not any(r.get("CPU", 0) >= cpus and r.get("GPU", 0) >= gpus for r in nodes):
            raise UserError(f"cell {cell.name!r} needs {cpus:g} CPU(s) and {gpus:g} GPU(s) on one node; no node of the "
                            f"Ray cluster has them (ray status lists them): add such a node (ray start --address=... "
                            f"--num-gpus=1) or lower ray.cpus_per_cell / ray.gpus_per_cell")


def _in_process(order: list[Cell], finish: Callable, log) -> None:
    for cell in order:
        try:
            result = cell.fn(*cell.args, log=log)
        except UserError as e:
            raise UserError(f"{e} (in cell {cell.name!r})") from None
        finish(cell, result)


def _order(cells: Sequence[Cell]) -> list[Cell]:
    """The cells in an order that respects ``after`` (the given order where it does)."""
    keys = {c.key for c in cells}
    done: set[tuple] = set()
    left, out = list(cells), []
    while left:
        ready = [c for c in left if all(a in done or a not in keys for a in c.after)]
        if not ready:
            raise ValueError(f"cells {[c.name for c in left]} wait on each other")
        out.append(ready[0])
        done.add(ready[0].key)
        left.remove(ready[0])
    return out


def run_grid(cells: Sequence[Cell], cfg: GridConfig, on_done: Callable[[Cell, Any], dict | None], *,
             tag: str = "grid", log: Callable[[str], None] = print, done_before: int = 0) -> None:
    """Runs ``cells`` (module docstring); ``on_done(cell, result)`` here as each finishes, once per key,
    returning the metrics of the grid's progress line (or None). ``done_before``: cells finished by
    an earlier run (resumed), counted in the line's i/N."""
    from a2a_jax.progress import Progress

    if len({c.key for c in cells}) != len(cells):
        raise ValueError("cell keys must be unique")
    order = _order(cells)  # refuses cycles before any work
    progress = Progress(tag, done_before + len(cells), unit="cells", start=done_before, emit=log)
    finished: set[tuple] = set()

    def finish(cell: Cell, result) -> None:
        if cell.key in finished:  # a duplicated run: its row is in already
            return
        metrics = on_done(cell, result) or {}
        finished.add(cell.key)
        progress.update(progress.done + 1, force=True, what=cell.name, **metrics)

    if not cells:
        return
    if in_process(cfg):
        progress.phase(f"{len(cells)} cells in this process")
        _in_process(order, finish, log)
        return
    started = connect(cfg)
    try:
        _run_on_ray(order, cfg, finish, progress, log)
    finally:
        if started:
            import ray

            ray.shutdown()


def _run_on_ray(cells: list[Cell], cfg: GridConfig, finish: Callable, progress, log) -> None:
    import ray
    from ray.exceptions import (
        GetTimeoutError,
        NodeDiedError,
        ObjectLostError,
        RayActorError,
        RayTaskError,
        WorkerCrashedError,
    )

    _check_feasible(cells, cfg)
    workers = auto_workers(cfg, len(cells))
    local = not cluster_address(cfg)
    cores = worker_cores(workers) if local else [[] for _ in range(workers)]
    env = {k: os.environ[k] for k in WORKER_ENV if k in os.environ}  # the driver's JAX memory share, on every host
    if local and all(len(c) == 1 for c in cores):
        env["XLA_FLAGS"] = single_thread_xla_flags(os.environ.get("XLA_FLAGS"))
    keys = {c.key for c in cells}
    pending = {c.key: c for c in cells}
    done: set[tuple] = set()
    retries: dict[tuple, int] = {}
    failed: list[tuple[Cell, str]] = []
    remote = ray.remote(_Worker)
    slots: list[_Slot] = []
    refs: dict[Any, tuple[_Slot, Cell | None]] = {}

    def start(spec: tuple[float, float], core: list[int]) -> None:
        handle = remote.options(num_cpus=spec[0], num_gpus=spec[1], max_restarts=0, max_concurrency=1,
                                scheduling_strategy="SPREAD").remote(core, accelerator_share_env(env, spec[1]))
        slot = _Slot(handle, spec, core)
        slots.append(slot)
        refs[handle.where.remote()] = (slot, None)

    def needed(spec) -> int:
        return sum(_spec(c, cfg) == spec for c in pending.values()) + sum(
            s.cell is not None for s in slots if s.spec == spec)

    specs = sorted({_spec(c, cfg) for c in cells})
    for i in range(workers):  # the workers shared over the specs by their cells, each spec one at least
        start(specs[i % len(specs)], cores[i])

    def ready_cells(spec) -> list[Cell]:
        return [c for c in pending.values() if _spec(c, cfg) == spec and all(a in done or a not in keys for a in c.after)]

    progress.phase(f"{len(cells)} cells on {workers} Ray worker(s) "
                   f"({'local, ' + str(int(ray.cluster_resources().get('CPU', 0))) + ' CPUs' if local else cluster_address(cfg)})")
    lost = 0
    try:
        while pending or any(s.cell is not None for s in slots):
            for slot in [s for s in slots if s.ready and s.cell is None]:
                ready = ready_cells(slot.spec)
                if not ready:
                    if not needed(slot.spec):  # nothing left of its kind: its resources go to the other workers
                        ray.kill(slot.handle)
                        slots.remove(slot)
                    continue
                held = {s.group for s in slots if s is not slot and s.group}
                cell = pending.pop(_pick(ready, slot.group, held).key)
                slot.cell, slot.group = cell, cell.group
                refs[slot.handle.run.remote(cell.fn, cell.args)] = (slot, cell)
            if not any(s.cell is not None for s in slots) and not any(ready_cells(sp) for sp in specs):
                break  # what is left waits on failed cells
            ready_refs, _ = ray.wait(list(refs), num_returns=1, timeout=60.0)
            if not ready_refs:
                if not any(s.cell is not None for s in slots):
                    log(f"[{progress.tag}] waiting for Ray to place a worker (ray status: the cluster's free resources)")
                continue
            ref = ready_refs[0]
            slot, cell = refs.pop(ref)
            try:
                value = ray.get(ref, timeout=60)
            except (RayActorError, WorkerCrashedError, NodeDiedError, ObjectLostError) as e:
                ray.kill(slot.handle)  # dead, or unreachable: not used again
                if slot in slots:
                    slots.remove(slot)
                lost += 1
                if lost > workers * (cfg.max_retries + 1):
                    raise RuntimeError(f"{lost} Ray workers died ({e}); see the lines above") from None
                start(slot.spec, slot.cores)  # a fresh worker (Ray places it where resources are free)
                if cell is None:
                    continue
                retries[cell.key] = retries.get(cell.key, 0) + 1
                if retries[cell.key] > cfg.max_retries:
                    failed.append((cell, f"its worker died {retries[cell.key]} times ({type(e).__name__})"))
                    log(f"[{progress.tag}] cell {cell.name!r} failed: its worker died {retries[cell.key]} times "
                        f"(ray.max_retries={cfg.max_retries})")
                else:
                    log(f"[{progress.tag}] cell {cell.name!r}: its worker died ({type(e).__name__}); retry "
                        f"{retries[cell.key]}/{cfg.max_retries}")
                    pending[cell.key] = cell
                continue
            except RayTaskError as e:
                slot.cell = None
                cause = e.cause
                if isinstance(cause, UserError):
                    raise UserError(f"{cause} (in cell {cell.name!r})") from None
                line = f"{type(cause).__name__}: {str(cause).strip().splitlines()[0] if str(cause).strip() else ''}"
                failed.append((cell, str(e)))
                log(f"[{progress.tag}] cell {cell.name!r} failed: {line}")
                continue
            except GetTimeoutError:
                raise RuntimeError(f"{f'cell {cell.name!r}' if cell else 'a Ray worker'}: its result did not arrive "
                                   "within 60 s of being ready") from None
            if cell is None:
                slot.ready = True
                continue
            slot.cell = None
            done.add(cell.key)
            finish(cell, value)
    finally:
        for slot in slots:
            ray.kill(slot.handle)
    if failed:
        raise RuntimeError(f"{len(failed)} cell(s) failed: {[c.name for c, _ in failed]} (and {len(pending)} waiting on "
                           f"them not run); the first:\n{failed[0][1]}")
