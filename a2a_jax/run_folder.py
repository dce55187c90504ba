"""An output folder: its lock and its atomic writes, shared by every verb that writes one.

* **Output-folder lock** (:func:`output_lock`): an ``fcntl.flock`` on ``<folder>/.lock`` held for
  the run, holding the writer's pid. A second writer is refused by name; the kernel drops the
  lock when its process dies (kill -9 included), so a stale ``.lock`` file never blocks a run.
* **Atomic writes** (:func:`atomic_file`, :func:`atomic_write_text`, :func:`atomic_dir`): written
  under a hidden temp name unique to the writer (``.<name>.<pid>-<random>.tmp``), fsynced, then
  renamed; a killed writer leaves only temp files, which :func:`remove_temp_files` deletes.
* **JSONL logs** (:func:`read_jsonl`, :func:`jsonl_append`, :func:`jsonl_keep`): one JSON object a
  line; a corrupt line is named.
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import os
import pathlib
import secrets
import shutil
from typing import Iterator

from a2a_jax.errors import UserError

LOCK_FILE = ".lock"
TMP_SUFFIX = ".tmp"


class OutputLockedError(UserError):
    """Another process holds the output folder's lock."""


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
