"""What every training run, and every verb that writes an output folder, shares.

* **Output-folder lock** (:func:`output_lock`): an ``fcntl.flock`` on ``<folder>/.lock`` held for
  the run, holding the writer's pid. A second writer is refused by name; the kernel drops the
  lock when its process dies (kill -9 included), so a stale ``.lock`` file never blocks a run.
* **Atomic writes** (:func:`atomic_file`, :func:`atomic_write_text`, :func:`atomic_dir`): written
  under a hidden temp name unique to the writer (``.<name>.<pid>-<random>.tmp``), fsynced, then
  renamed; a killed writer leaves only temp files, which :func:`remove_temp_files` deletes.
* **Resume rule** (:func:`open_run`, :func:`check_resumable`): a folder with checkpoints is only
  continued with ``resume=true``, and only if every field in the trainer's ``must_match`` (the
  fields that change what step s computes) equals the saved ``config.yaml``'s; the rest (how
  long, where, how often to log and save) may change.
* **Scalar logs** (:class:`ScalarLog`): ``metrics.csv`` + ``metrics.jsonl`` (+ TensorBoard when
  tensorboardX is importable); on resume the rows past the restored step are dropped
  (:func:`jsonl_keep`), so a killed and resumed run logs what an uninterrupted one does.
* **Checkpoints you can trust** (:class:`Checkpoints`, :func:`write_checksums`): each step folder
  holds ``checksums.json``, the sha256 of each of its files, written once the folder is complete;
  a checkpoint is read only after it verifies. Resuming (:func:`resume`), the ones that do not
  verify are named, moved to ``unverified_checkpoints/`` and the run goes on from the newest that
  does; when none does it refuses (:class:`CheckpointError`, exit 2).
* **The training loop** (:func:`train_loop`, :class:`Hooks`, :class:`StepLog`): every trainer's
  step, NaN stop, log, report and checkpoint, with its closes in one ``finally``.
* **NaN stop** (:func:`stop_if_nonfinite`): a non-finite loss raises :class:`NonFiniteError`
  naming the step and the newest checkpoint that verifies (checkpoints are only written after a
  finite loss, so it is the last good state).
* **Reading a run** (:func:`load_run`): its config, model and the state of a checkpoint that verifies.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import fcntl
import hashlib
import io
import json
import math
import os
import pathlib
import re
import secrets
import shutil
import time
from typing import Any, Callable, Iterator, Sequence

import numpy as np
import yaml

from a2a_jax.config import ConfigError, from_dict, load_config, to_dict
from a2a_jax.errors import MissingFileError, UserError
from a2a_jax.progress import Progress

LOCK_FILE = ".lock"
TMP_SUFFIX = ".tmp"
LOG_FIELDS = ("step", "loss", "grad_norm", "steps_per_s")
CHECKSUMS = "checksums.json"
UNVERIFIED = "unverified_checkpoints"


class OutputLockedError(UserError):
    """Another process holds the output folder's lock."""


class NonFiniteError(UserError, FloatingPointError):
    """A loss or training metric became NaN/inf; the run stopped."""


class CheckpointError(UserError):
    """A checkpoint does not verify against its checksums, or cannot be read."""


# ---------------------------------------------------------------------------------- locking


_HANDED_OVER: dict[str, bool] = {}  # real path -> taken over; folders a caller locked for the code it runs


@contextlib.contextmanager
def output_lock(folder: str | pathlib.Path, key: str = "out_dir", *, hand_over: bool = False) -> Iterator[pathlib.Path]:
    """``with output_lock(out): ...``: creates ``out`` and holds ``out/.lock`` exclusively for the
    block; refuses (``OutputLockedError``, naming the holder's pid and the setting ``key`` that
    names the folder) while another holds it. ``hand_over``: the first ``output_lock(out)`` inside
    the block takes this lock over instead of refusing (the CLI locks a verb's folder before its
    imports). A folder this call created (with the parents it made) goes again when the block
    fails having done no work (:func:`did_no_work`)."""
    folder = pathlib.Path(folder)
    real = os.path.realpath(folder)
    if _HANDED_OVER.get(real) is False:
        _HANDED_OVER[real] = True
        try:
            yield folder
        finally:
            _HANDED_OVER[real] = False
        return
    created = [p for p in (folder, *folder.parents) if not p.exists()]  # the folder, then the parents made for it
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise OutputLockedError(f"{folder} is being written by another a2a process (pid {holder}); wait for it "
                                    f"or choose another {key}=") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        if hand_over:
            _HANDED_OVER[real] = False
        try:
            yield folder
        except BaseException:
            if created and did_no_work(folder):
                shutil.rmtree(folder, ignore_errors=True)
                for parent in created[1:]:
                    with contextlib.suppress(OSError):
                        parent.rmdir()
            raise
    finally:
        if hand_over:
            _HANDED_OVER.pop(real, None)
        os.close(fd)  # releases the lock


def did_no_work(folder: pathlib.Path) -> bool:
    """Whether ``folder`` holds nothing but its lock, ``config.yaml``, temp files and empty folders."""
    return all(p.is_dir() or p.name.endswith(TMP_SUFFIX) or p.relative_to(folder).as_posix() in (LOCK_FILE, "config.yaml")
               for p in folder.rglob("*"))


# ---------------------------------------------------------------------------- atomic writes


def temp_path(path: pathlib.Path) -> pathlib.Path:
    """A hidden temp name beside ``path``, unique to this writer."""
    return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}{TMP_SUFFIX}")


def _fsync_dir(path: pathlib.Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_file(path: str | pathlib.Path) -> Iterator[io.BufferedWriter]:
    """``with atomic_file(p) as f: f.write(...)``: ``p`` appears, complete, only on success."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)
    try:
        with open(tmp, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: str | pathlib.Path, text: str) -> None:
    with atomic_file(path) as f:
        f.write(text.encode())


@contextlib.contextmanager
def atomic_dir(final: str | pathlib.Path) -> Iterator[pathlib.Path]:
    """``with atomic_dir(p) as tmp: write into tmp``: ``p`` appears, complete, only on success
    (a previous ``p`` is replaced); a killed writer leaves only a hidden temp folder."""
    final = pathlib.Path(final)
    tmp = temp_path(final)
    tmp.mkdir(parents=True)
    try:
        yield tmp
        for f in tmp.rglob("*"):
            if f.is_file():
                with open(f, "rb") as fh:
                    os.fsync(fh.fileno())
        old = temp_path(final)
        if final.exists():
            final.rename(old)
        tmp.rename(final)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def remove_temp_files(root: str | pathlib.Path) -> list[pathlib.Path]:
    """Deletes the temp files and folders killed writers left under ``root`` (call it holding
    ``root``'s lock: then no live writer has any); returns them."""
    stale = sorted(p for p in pathlib.Path(root).rglob(f".*{TMP_SUFFIX}") if p.exists())
    for p in stale:
        shutil.rmtree(p) if p.is_dir() else p.unlink(missing_ok=True)
    return stale


# ------------------------------------------------------------------------------ JSONL, logs


def read_jsonl(path: pathlib.Path) -> list[dict]:
    if not path.exists():
        return []
    rows = []
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                raise UserError(f"{path} line {i} is not JSON (a corrupt log); delete the line or the file") from None
    return rows


def jsonl_append(path: pathlib.Path, row: dict) -> None:
    with open(path, "a") as f:
        f.write(json.dumps(row) + "\n")


def jsonl_keep(path: pathlib.Path, max_step: int | None) -> list[dict]:
    """Drops the rows of ``path`` with ``step > max_step`` (all of them when None); returns the rest."""
    if max_step is None:
        path.unlink(missing_ok=True)
        return []
    rows = [r for r in read_jsonl(path) if r["step"] <= max_step]
    if path.exists():
        atomic_write_text(path, "".join(json.dumps(r) + "\n" for r in rows))
    return rows


class ScalarLog:
    """``metrics.csv`` + ``metrics.jsonl`` (columns ``fields``), and TensorBoard events in ``tb/``
    when tensorboardX is importable. ``resume_step``: None starts fresh, else rows past it go."""

    def __init__(self, run_dir: pathlib.Path, resume_step: int | None, tag: str, fields: Sequence[str] = LOG_FIELDS):
        self.fields = tuple(fields)
        self.csv_path, self.jsonl_path = run_dir / "metrics.csv", run_dir / "metrics.jsonl"
        rows = jsonl_keep(self.jsonl_path, resume_step)
        if resume_step is None:
            self.csv_path.unlink(missing_ok=True)
        elif self.jsonl_path.exists():
            buf = io.StringIO(newline="")
            writer = csv.DictWriter(buf, self.fields)
            writer.writeheader()
            writer.writerows(rows)
            atomic_write_text(self.csv_path, buf.getvalue())
        try:
            from tensorboardX import SummaryWriter

            self.tb = SummaryWriter(str(run_dir / "tb"), purge_step=resume_step)
        except ImportError:
            self.tb = None
            print(f"[{tag}] tensorboardX not installed: scalar logs go to metrics.csv / metrics.jsonl only")

    def write(self, row: dict[str, float]) -> None:
        new = not self.csv_path.exists()
        with open(self.csv_path, "a", newline="") as f:
            writer = csv.DictWriter(f, self.fields)
            if new:
                writer.writeheader()
            writer.writerow(row)
        jsonl_append(self.jsonl_path, row)
        if self.tb is not None:
            for k, v in row.items():
                if k != "step":
                    self.tb.add_scalar(f"train/{k}", v, int(row["step"]))

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()


@dataclasses.dataclass
class LogWindow:
    """Per-step (loss, grad_norm) since the last log row; ``row`` averages them."""

    losses: list[float] = dataclasses.field(default_factory=list)
    grads: list[float] = dataclasses.field(default_factory=list)

    def add(self, loss: float, grad_norm: float) -> None:
        self.losses.append(loss)
        self.grads.append(grad_norm)

    def row(self, step: int, seconds: float) -> dict[str, float]:
        row = {"step": step, "loss": float(np.mean(self.losses)), "grad_norm": float(np.mean(self.grads)),
               "steps_per_s": len(self.losses) / seconds}
        self.losses, self.grads = [], []
        return row


# ------------------------------------------------------------------------------ resume rule


def check_resumable(run_dir: pathlib.Path, cfg: Any, must_match: Sequence[str]) -> None:
    """Refuses (``ConfigError``) to continue ``run_dir`` when a field of ``must_match`` differs
    from its saved ``config.yaml``."""
    path = run_dir / "config.yaml"
    if not path.is_file():
        raise ConfigError(f"cannot resume {run_dir}: it has checkpoints but no config.yaml; choose a new out_dir=")
    saved = from_dict(type(cfg), yaml.safe_load(path.read_text()))
    for name in must_match:
        if getattr(saved, name) != getattr(cfg, name):
            raise ConfigError(f"cannot resume {run_dir}: {name} was {getattr(saved, name)!r}, now {getattr(cfg, name)!r}")


def open_run(run_dir: pathlib.Path, cfg: Any, latest: int | None, *, must_match: Sequence[str], tag: str) -> None:
    """The resume rule for a run whose newest checkpoint is ``latest`` (None: none): with one,
    requires ``cfg.resume`` and :func:`check_resumable`; then writes ``config.yaml``."""
    if latest is not None:
        if not cfg.resume:
            raise ConfigError(f"{run_dir} already has checkpoints (newest: step {latest}); pass resume=true or a "
                              "new out_dir")
        check_resumable(run_dir, cfg, must_match)
        print(f"[{tag}] resuming from step {latest} in {run_dir}", flush=True)
    atomic_write_text(run_dir / "config.yaml", yaml.safe_dump(to_dict(cfg), sort_keys=False))


def fields_except(cfg_type: type, may_change: Sequence[str]) -> tuple[str, ...]:
    """Every field of the config dataclass ``cfg_type`` but ``may_change``."""
    return tuple(f.name for f in dataclasses.fields(cfg_type) if f.name not in may_change)


# ------------------------------------------------------------------------------ checkpoints


def init_key(seed: int):
    """Key for parameter init: the "rbg" PRNG (XLA RngBitGenerator) compiles ~6x faster than threefry
    on CPU for the ~100 initialiser draws; the same seed gives the same init on a given backend."""
    import jax

    return jax.random.key(seed, impl="rbg")


def file_sha256(path: pathlib.Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_checksums(folder: pathlib.Path) -> None:
    """``folder/checksums.json`` (atomically): {relative path: sha256} of every file under ``folder``."""
    sums = {p.relative_to(folder).as_posix(): file_sha256(p) for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != CHECKSUMS}
    atomic_write_text(folder / CHECKSUMS, json.dumps(sums, indent=0, sort_keys=True))


def checksum_problem(folder: pathlib.Path) -> str | None:
    """Why ``folder`` does not verify against its ``checksums.json``; None when it does."""
    try:
        sums = json.loads((folder / CHECKSUMS).read_text())
    except FileNotFoundError:
        return f"it has no {CHECKSUMS} (its writer was stopped before the end, or it predates checksums)"
    except (OSError, ValueError):
        return f"its {CHECKSUMS} is unreadable"
    if not isinstance(sums, dict) or not sums:
        return f"its {CHECKSUMS} lists no files"
    for name, digest in sums.items():
        path = folder / name
        if not path.is_file():
            return f"{name} is missing"
        if file_sha256(path) != digest:
            return f"{name} does not match its sha256 (the file changed after it was written)"
    return None


class Checkpoints:
    """The checkpoints of ``run_dir``: ``checkpoints/<step>/`` (orbax, atomic), each verified by its
    ``checksums.json``; the newest ``keep`` are kept. Subclasses change the folder name and the
    format (:meth:`name`, :meth:`write`, :meth:`read`)."""

    pattern = re.compile(r"\d+")

    def __init__(self, run_dir: str | pathlib.Path, keep: int = 3):
        self.run_dir, self.keep = pathlib.Path(run_dir), keep
        self.root = self.run_dir / "checkpoints"
        self._mgr = None

    def name(self, step: int) -> str:
        return str(step)

    def folder(self, step: int) -> pathlib.Path:
        return self.root / self.name(step)

    def steps(self) -> list[int]:
        """Every step with a complete folder, verified or not, oldest first."""
        if not self.root.is_dir():
            return []
        return sorted(int(m.group(m.lastindex or 0)) for p in self.root.iterdir()
                      if p.is_dir() and (m := self.pattern.fullmatch(p.name)))

    def problem(self, step: int) -> str | None:
        return checksum_problem(self.folder(step))

    def last_good(self) -> int | None:
        """The newest step that verifies (None: none)."""
        return next((s for s in reversed(self.steps()) if self.problem(s) is None), None)

    def newest(self, tag: str) -> int | None:
        """The newest step that verifies, for resuming (the caller holds the run's lock). The
        steps that do not verify move to ``unverified_checkpoints/``, each named on the log;
        refuses (:class:`CheckpointError`) when there are steps and none verifies."""
        problems = {s: self.problem(s) for s in self.steps()}
        good = [s for s, why in problems.items() if why is None]
        bad = {s: why for s, why in problems.items() if why is not None}
        if bad and not good:
            listed = "; ".join(f"step {s}: {why}" for s, why in sorted(bad.items(), reverse=True))
            raise CheckpointError(f"no checkpoint in {self.root} verifies ({listed}); move them away to start "
                                  "over, or choose another out_dir=")
        for s, why in bad.items():
            aside = self.run_dir / UNVERIFIED / self.name(s)
            if aside.exists():
                aside = aside.with_name(f"{aside.name}-{secrets.token_hex(3)}")
            aside.parent.mkdir(parents=True, exist_ok=True)
            self.folder(s).rename(aside)
            print(f"[{tag}] checkpoint step {s} in {self.root} does not verify: {why}; moved to {aside}", flush=True)
        if bad:
            print(f"[{tag}] resuming from step {good[-1]}, the newest checkpoint that verifies", flush=True)
        return good[-1] if good else None

    def save(self, step: int, state: Any) -> pathlib.Path:
        """Writes checkpoint ``step`` of ``state`` with its checksums; keeps the newest ``keep``."""
        self.write(step, state)
        write_checksums(self.folder(step))
        return self.folder(step)

    def restore(self, step: int, target: Any) -> Any:
        """Checkpoint ``step`` into the structure (and shardings) of ``target``, once it verifies."""
        why = self.problem(step) if self.folder(step).is_dir() else "it does not exist"
        if why is not None:
            raise CheckpointError(f"checkpoint step {step} in {self.root} cannot be used: {why}")
        try:
            return self.read(step, target)
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise CheckpointError(f"checkpoint step {step} in {self.root} cannot be read into this run's state "
                                  f"({type(e).__name__}: {str(e)[:200]})") from e

    def write(self, step: int, state: Any) -> None:
        import orbax.checkpoint as ocp

        self.manager().save(step, args=ocp.args.StandardSave(state))
        self.manager().wait_until_finished()

    def read(self, step: int, target: Any) -> Any:
        import orbax.checkpoint as ocp

        return self.manager().restore(step, args=ocp.args.StandardRestore(target))

    def manager(self):
        """The orbax CheckpointManager of ``checkpoints/`` (made on first use)."""
        if self._mgr is None:
            import orbax.checkpoint as ocp

            self._mgr = ocp.CheckpointManager(self.root.absolute(), options=ocp.CheckpointManagerOptions(
                max_to_keep=self.keep, create=True))
        return self._mgr

    def close(self) -> None:
        if self._mgr is not None:
            self._mgr.wait_until_finished()
            self._mgr.close()
            self._mgr = None


def resume(store: Checkpoints, cfg: Any, *, must_match: Sequence[str], tag: str) -> int | None:
    """The resume rule (:func:`open_run`) on ``store``'s run, then its newest checkpoint that
    verifies (:meth:`Checkpoints.newest`; None: start fresh). Writes ``config.yaml``."""
    steps = store.steps()
    open_run(store.run_dir, cfg, steps[-1] if steps else None, must_match=must_match, tag=tag)
    return store.newest(tag)


# ------------------------------------------------------------------------------ reading a run


@dataclasses.dataclass(frozen=True)
class RunKind:
    """How to read one trainer's run folder."""

    config: type  # the config dataclass of its config.yaml
    model: Callable[[Any], Any]  # config -> the model
    target: Callable[[Any, Any], Any]  # (config, model) -> the (abstract) state a checkpoint restores into
    verb: str  # the verb that trains one


@dataclasses.dataclass(frozen=True)
class LoadedRun:
    config: Any
    model: Any
    state: Any
    step: int


def load_run(run_dir: str | pathlib.Path, kind: RunKind, step: int | None = None) -> LoadedRun:
    """A run's config, model and the state of checkpoint ``step`` (default: the newest that
    verifies; a newer one that does not is named on the log)."""
    run_dir = pathlib.Path(run_dir)
    if not (run_dir / "config.yaml").is_file():
        raise MissingFileError(f"no a2a {kind.verb} run at {str(run_dir)!r} (no config.yaml); train one with "
                               f"a2a {kind.verb}")
    cfg = load_config(kind.config, run_dir / "config.yaml")
    store = Checkpoints(run_dir, cfg.keep_checkpoints)
    if step is None:
        steps, step = store.steps(), store.last_good()
        if step is None:
            raise MissingFileError(f"no checkpoint in {store.root} verifies (steps present: {steps or 'none'}); "
                                   f"train with a2a {kind.verb} out_dir={run_dir}")
        if step != steps[-1]:
            print(f"[{kind.verb}] checkpoint step {steps[-1]} in {store.root} does not verify: "
                  f"{store.problem(steps[-1])}; using step {step}", flush=True)
    model = kind.model(cfg)
    try:
        return LoadedRun(cfg, model, store.restore(step, kind.target(cfg, model)), step)
    finally:
        store.close()


# ---------------------------------------------------------------------------------- NaN stop


def stop_if_nonfinite(values: dict[str, float], step: int, last_good: Callable[[], int | None],
                      ckpt_dir: pathlib.Path, what: str = "loss") -> None:
    """Raises :class:`NonFiniteError` naming ``step`` and the last good checkpoint when a value of
    ``values`` is NaN/inf (``what``: the message's name of the values)."""
    bad = {k: v for k, v in values.items() if not math.isfinite(v)}
    if bad:
        good = last_good()
        shown = " ".join(f"{v}" if len(values) == 1 else f"{k}={v}" for k, v in bad.items())
        raise NonFiniteError(f"non-finite {what} {shown} at step {step}; stopped. Last good checkpoint: "
                             + (f"step {good} in {ckpt_dir}" if good is not None else "none"))


# ------------------------------------------------------------------------------ the loop


def loss_of(metrics: dict) -> dict[str, float]:
    return {"loss": float(metrics["loss"])}


@dataclasses.dataclass(frozen=True)
class Hooks:
    """What a trainer does around its step ``s`` in :func:`train_loop`, in this order."""

    log: Callable[[int, dict], None]  # the step's metrics, once they passed the NaN stop
    save: Callable[[int, Any], None]  # a checkpoint of the state, every ckpt_every steps and at the last
    ckpt_every: int
    report: Callable[[int, Any], None] | None = None  # before the checkpoint: samples, evaluations
    after: Callable[[int], None] | None = None  # once the step is done
    checked: Callable[[dict], dict[str, float]] = loss_of  # the metrics the NaN stop checks
    what: str = "loss"  # their name in its message
    close: Sequence[Callable[[], None]] = ()  # run when the loop ends, however it ends


def train_loop(state: Any, steps: range, step_fn: Callable[[Any, int], tuple[Any, dict]], hooks: Hooks,
               store: Checkpoints) -> Any:
    """Runs ``state, metrics = step_fn(state, s)`` for each ``s`` of ``steps`` with the NaN stop
    (naming ``store``'s newest checkpoint that verifies) and ``hooks``; returns the last state."""
    try:
        for s in steps:
            state, metrics = step_fn(state, s)
            stop_if_nonfinite(hooks.checked(metrics), s, store.last_good, store.root, hooks.what)
            hooks.log(s, metrics)
            if hooks.report is not None:
                hooks.report(s, state)
            if s % hooks.ckpt_every == 0 or s == steps[-1]:
                hooks.save(s, state)
            if hooks.after is not None:
                hooks.after(s)
    finally:
        for close in (*hooks.close, store.close):
            close()
    return state


class StepLog:
    """The log of a trainer whose steps give ``loss`` and ``grad_norm``: each step's loss in
    ``losses``; every ``every`` steps and at ``total`` their mean in a :class:`ScalarLog` row and a
    progress line (``what(step)``: what it says is happening)."""

    def __init__(self, run_dir: pathlib.Path, latest: int | None, tag: str, *, total: int, every: int, start: int,
                 first: str = "compiling the train step", what: Callable[[int], str] = lambda s: "training"):
        self.scalars = ScalarLog(run_dir, latest, tag)
        self.progress = Progress(tag, total, start=start, what=first)
        self.total, self.every, self.what = total, every, what
        self.losses: list[float] = []
        self.window = LogWindow()
        self.t_last = time.perf_counter()

    def __call__(self, step: int, metrics: dict) -> None:
        loss = float(metrics["loss"])
        self.losses.append(loss)
        self.window.add(loss, float(metrics["grad_norm"]))
        if step % self.every == 0 or step == self.total:
            row = self.window.row(step, time.perf_counter() - self.t_last)
            self.scalars.write(row)
            self.progress.update(step, force=True, what=self.what(step), loss=row["loss"], grad=row["grad_norm"])
            self.t_last = time.perf_counter()
        else:
            self.progress.update(step, what=self.what(step))

    def close(self) -> None:
        self.progress.close()
        self.scalars.close()
