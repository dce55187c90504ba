"""A training run's checkpoints: the resume rule, checksums, and reading a run back.

* **Resume rule** (:func:`open_run`, :func:`check_resumable`): a folder with checkpoints is only
  continued with ``resume=true``, and only if every field in the trainer's ``must_match`` (the
  fields that change what step s computes) equals the saved ``config.yaml``'s; the rest (how
  long, where, how often to log and save) may change.
* **Checkpoints you can trust** (:class:`Checkpoints`, :func:`write_checksums`): each step folder
  holds ``checksums.json``, the sha256 of each of its files, written once the folder is complete;
  a checkpoint is read only after it verifies. Resuming (:func:`resume`), the ones that do not
  verify are named, moved to ``unverified_checkpoints/`` and the run goes on from the newest that
  does; when none does it refuses (:class:`CheckpointError`, exit 2).
* **Reading a run** (:func:`load_run`): its config, model and the state of a checkpoint that verifies.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib
import re
import secrets
from typing import Any, Callable, Sequence

import yaml

from a2a_jax.config import ConfigError, from_dict, load_config, to_dict
from a2a_jax.errors import MissingFileError, UserError
from a2a_jax.run_folder import atomic_write_text

CHECKSUMS = "checksums.json"
UNVERIFIED = "unverified_checkpoints"


class CheckpointError(UserError):
    """A checkpoint does not verify against its checksums, or cannot be read."""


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
