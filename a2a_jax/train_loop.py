"""The one training loop every trainer runs (in-domain, prior, IDM, TD-MPC supervision, and the
torch finetune / DreamBooth trainers of :mod:`ports.adaptation`).

* **The loop** (:func:`train_loop`, :class:`Hooks`): each step, its NaN stop, log, report and
  checkpoint, with the closes in one ``finally``.
* **NaN stop** (:func:`stop_if_nonfinite`): a non-finite loss raises :class:`NonFiniteError`
  naming the step and the newest checkpoint that verifies (checkpoints are only written after a
  finite loss, so it is the last good state).
* **Scalar logs** (:class:`ScalarLog`, :class:`StepLog`): ``metrics.csv`` + ``metrics.jsonl``
  (+ TensorBoard when tensorboardX is importable); on resume the rows past the restored step are
  dropped, so a killed and resumed run logs what an uninterrupted one does.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import pathlib
import time
from typing import Any, Callable, Sequence

import numpy as np

from a2a_jax.checkpoints import Checkpoints
from a2a_jax.errors import UserError
from a2a_jax.progress import Progress
from a2a_jax.run_folder import atomic_write_text, jsonl_append, jsonl_keep

LOG_FIELDS = ("step", "loss", "grad_norm", "steps_per_s")


class NonFiniteError(UserError, FloatingPointError):
    """A loss or training metric became NaN/inf; the run stopped."""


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


def init_key(seed: int):
    """Key for parameter init: the "rbg" PRNG (XLA RngBitGenerator) compiles ~6x faster than threefry
    on CPU for the ~100 initialiser draws; the same seed gives the same init on a given backend."""
    import jax

    return jax.random.key(seed, impl="rbg")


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
