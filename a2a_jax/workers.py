"""Jobs with dependencies over worker processes: how the miniature spreads its stages and
(method, task) cells over a CPU's cores.

On this project's 2-core CPU, XLA's intra-op threads buy nothing for the miniature's small
models (one thread plans as fast as two, and trains the in-domain model 1.25x faster;
docs/miniature.md), so two single-threaded processes do about twice the work of one. A
:class:`Job` names a module-level function (it is pickled to the worker), its arguments, the
jobs it waits for and a ``group``: jobs of one group go to the worker that ran the group last,
which still holds its models and compiled functions. Results come back to the caller's
``on_done`` in the parent, the only writer of shared files.

Workers are spawned processes (nothing of the parent's JAX state is inherited), each pinned to
its share of the cores (one core: XLA's Eigen threads off too); each dies with
the parent (kill -9 included) and stops when a job fails, so a failed run leaves only what
finished jobs wrote: the callers' jobs resume. ``workers=1`` runs every job here, in order.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import queue
import signal
import traceback
from typing import Any, Callable, Sequence

from a2a_jax.errors import UserError


@dataclasses.dataclass(frozen=True)
class Job:
    name: str  # unique; what logs and ``after`` call it
    fn: Callable[..., Any]  # module-level: fn(*args, log=line_sink) -> a picklable result
    args: tuple = ()
    after: tuple[str, ...] = ()  # jobs that must finish first (names not among the jobs run count as done)
    group: str = ""  # jobs that share loaded models / compiles: kept on one worker where possible


def worker_count(requested: int) -> int:
    """``requested`` workers, or for 0 one per CPU core up to 4 on a CPU and 1 on an accelerator."""
    if requested:
        return requested
    import jax

    return min(os.cpu_count() or 1, 4) if jax.default_backend() == "cpu" else 1


def worker_cores(workers: int) -> list[list[int]]:
    """The CPU cores of each worker: this process's cores split into ``workers`` contiguous shares
    (XLA sizes its thread pool to the cores a process may run on)."""
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < workers:
        return [[cores[i % len(cores)]] for i in range(workers)]
    share = len(cores) // workers
    return [cores[i * share:(i + 1) * share] for i in range(workers)]


SINGLE_THREAD_FLAGS = "--xla_cpu_multi_thread_eigen=false"  # XLA_FLAGS of a worker with one core


def single_thread_xla_flags(flags: str | None) -> str:
    """``flags`` (an XLA_FLAGS value, or None) with XLA's Eigen threads turned off."""
    return f"{flags or ''} {SINGLE_THREAD_FLAGS}".strip()


def _die_with_parent() -> None:
    try:  # Linux: SIGKILL this worker when its parent dies, however it dies
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _worker(index: int, cores: list[int], inbox, outbox) -> None:
    _die_with_parent()
    os.sched_setaffinity(0, cores)  # before JAX starts its CPU backend
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the parent, which stops the workers
    while (job := inbox.get()) is not None:
        log = lambda line: outbox.put(("log", index, line))
        try:
            outbox.put(("done", index, job.name, job.fn(*job.args, log=log)))
        except UserError as e:
            outbox.put(("user_error", index, job.name, str(e)))
        except BaseException:  # noqa: BLE001 (any failure ends the run, reported in the parent)
            outbox.put(("error", index, job.name, traceback.format_exc()))


def _pick(ready: list[Job], last: str, held: set[str]) -> Job:
    """The worker's next job: one of the group it ran last, else of a group no worker holds, else any."""
    return next((j for j in ready if j.group and j.group == last), None) or \
        next((j for j in ready if j.group not in held), ready[0])


def run_jobs(jobs: Sequence[Job], workers: int, on_done: Callable[[Job, Any], None],
             log: Callable[[str], None] = print) -> None:
    """Runs ``jobs``, each after its ``after``, on ``workers`` processes (1: here, in order);
    ``on_done(job, result)`` in this process as each finishes. A job's UserError is raised here as
    a UserError naming the job; any other failure as a RuntimeError carrying the worker's traceback."""
    names = {j.name for j in jobs}
    if len(names) != len(jobs):
        raise ValueError("job names must be unique")
    pending = {j.name: dataclasses.replace(j, after=tuple(a for a in j.after if a in names)) for j in jobs}
    done: set[str] = set()

    def ready() -> list[Job]:
        return [j for j in pending.values() if set(j.after) <= done]

    if workers <= 1:
        while pending:
            if not ready():
                raise ValueError(f"jobs {sorted(pending)} wait on each other")
            job = pending.pop(ready()[0].name)
            on_done(job, job.fn(*job.args, log=log))
            done.add(job.name)
        return
    ctx = mp.get_context("spawn")
    outbox = ctx.Queue()
    inboxes, procs = [], []
    cores = worker_cores(workers)
    saved = os.environ.get("XLA_FLAGS")
    if all(len(c) == 1 for c in cores):
        os.environ["XLA_FLAGS"] = single_thread_xla_flags(saved)
    try:
        for i in range(workers):
            inboxes.append(ctx.Queue())
            procs.append(ctx.Process(target=_worker, args=(i, cores[i], inboxes[i], outbox), daemon=True))
            procs[i].start()
    finally:  # this process's own flags as they were (the workers have read theirs)
        if saved is None:
            os.environ.pop("XLA_FLAGS", None)
        else:
            os.environ["XLA_FLAGS"] = saved
    running: dict[int, Job] = {}
    last = [""] * workers
    try:
        while pending or running:
            for i in [i for i in range(workers) if i not in running]:
                if not ready():
                    break
                held = {last[k] for k in range(workers) if k != i and last[k]}
                job = pending.pop(_pick(ready(), last[i], held).name)
                running[i], last[i] = job, job.group
                inboxes[i].put(job)
            if not running:
                raise ValueError(f"jobs {sorted(pending)} wait on each other")
            try:
                kind, i, *rest = outbox.get(timeout=5.0)
            except queue.Empty:
                dead = [i for i in running if not procs[i].is_alive()]
                if dead:
                    raise RuntimeError(f"worker {dead[0]} died (exit code {procs[dead[0]].exitcode}) running job "
                                       f"{running[dead[0]].name!r}; rerun to resume")
                continue
            if kind == "log":
                log(rest[0])
                continue
            job = running.pop(i)
            if kind == "user_error":
                raise UserError(f"{rest[1]} (in job {job.name!r})")
            if kind == "error":
                raise RuntimeError(f"job {job.name!r} failed in worker {i}:\n{rest[1]}")
            done.add(job.name)
            on_done(job, rest[1])
    finally:
        for i, p in enumerate(procs):
            if p.is_alive():
                if running:
                    p.terminate()
                else:
                    inboxes[i].put(None)
        for p in procs:
            p.join(timeout=10)
            if p.is_alive():
                p.kill()
