"""On-disk format of a demonstration dataset (``a2a-demos``, version 1).

One folder per dataset::

    <root>/manifest.json                       what the dataset holds (below)
    <root>/shards/<task>/<policy>-<index:05d>.npz

A shard is one batch of episodes of one task under one policy, a zip of ``.npy`` arrays
(``numpy.load`` reads it), every member with a fixed timestamp so the same arrays give the
same bytes. ``E`` episodes, ``T`` = the longest episode's env steps in the shard::

    frames   uint8   (E, T+1, H, W, 3)  frame 0 = the reset state, frame t = after step t
    actions  float32 (E, T, A)          action t takes frame t to frame t+1
    rewards  float32 (E, T)             reward of step t (env step t+1)
    success  bool    (E, T)             success flag after step t
    length   int32   (E,)               env steps of each episode; frames 0..length valid
    obs, qpos, qvel, mocap_pos, mocap_quat   (E, T+1, ...) float32, the state at each frame
    cam_pos, cam_dir float32 (E, T+1, 3), look uint8 (E, T+1)   only with per-episode views
        (a corpus' ``views``, ports/corpus_views.py): the camera's position and unit viewing
        direction and the look (index into ports.metaworld_corpus.LOOK_NAMES) of each frame

Entries past an episode's ``length`` are zeros (padding).

``manifest.json`` (sorted keys, no timestamps, so it is deterministic too): ``format``,
``version``, ``config`` (the collection config without its output path: tasks, policy mix,
counts, episode length, seed, render = resolution and camera, physics), ``prompts`` (per task:
in-domain, AnimateDiff, DreamBooth identifier), ``counts`` (per task and total: episodes,
successes, frames), ``complete``, and ``shards``: one entry per shard with its ``file``,
``task``, ``policy``, ``index``, ``episodes``, ``steps``, ``lengths``, ``first_success``
(1-based step, -1 never), ``bytes`` and ``sha256``.

Every file is written atomically (:func:`a2a_jax.run_folder.atomic_file`): to a hidden temp file beside
it whose name is unique to the writer, fsynced, then renamed, so an interrupted writer leaves no
partial file under a real name. A writer holds the dataset folder's lock (:func:`a2a_jax.run_folder.output_lock`).
"""

from __future__ import annotations

import hashlib
import json
import pathlib
import zipfile
from typing import Any

import numpy as np

from a2a_jax.errors import UserError
from a2a_jax.run_folder import atomic_file

FORMAT, VERSION = "a2a-demos", 1
MANIFEST = "manifest.json"
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


class DatasetError(UserError, ValueError):
    """A dataset folder is missing, of another format or version, incomplete, or lacks what was asked."""


class ChecksumError(DatasetError):
    """A shard's bytes do not match the sha256 in the manifest."""


def shard_file(task: str, policy: str, index: int) -> str:
    """Shard path relative to the dataset root."""
    return f"shards/{task}/{policy}-{index:05d}.npz"


def write_npz(path: str | pathlib.Path, arrays: dict[str, np.ndarray], compress: bool = True) -> None:
    """Atomically writes ``arrays`` as an npz with fixed member timestamps (deflate level 1 if
    ``compress``): equal arrays give equal bytes."""
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with atomic_file(path) as f, zipfile.ZipFile(f, "w", method, compresslevel=1 if compress else None) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME)
            info.compress_type = method
            with zf.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.ascontiguousarray(arrays[name]), allow_pickle=False)


def sha256_file(path: str | pathlib.Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()


def check_shard(root: str | pathlib.Path, entry: dict[str, Any]) -> pathlib.Path:
    """The path of the shard a manifest ``entry`` names, after checking its sha256."""
    path = pathlib.Path(root) / entry["file"]
    if not path.is_file():
        raise DatasetError(f"shard {str(path)!r} listed in the manifest is missing")
    digest = sha256_file(path)
    if digest != entry["sha256"]:
        raise ChecksumError(f"shard {str(path)!r} fails its checksum: sha256 {digest}, manifest says "
                            f"{entry['sha256']}; delete it and rerun the collection to recollect it")
    return path


def read_shard(root: str | pathlib.Path, entry: dict[str, Any]) -> dict[str, np.ndarray]:
    """The arrays of the shard a manifest ``entry`` names, after checking its sha256."""
    with np.load(check_shard(root, entry), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def write_manifest(root: str | pathlib.Path, manifest: dict[str, Any]) -> None:
    with atomic_file(pathlib.Path(root) / MANIFEST) as f:
        f.write((json.dumps(manifest, indent=1, sort_keys=True) + "\n").encode())


def read_manifest(root: str | pathlib.Path) -> dict[str, Any]:
    """The manifest of the dataset at ``root``, refusing other formats and versions."""
    path = pathlib.Path(root) / MANIFEST
    if not path.is_file():
        raise DatasetError(f"no dataset at {str(root)!r}: {str(path)!r} does not exist")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DatasetError(f"{str(path)!r} is not valid JSON ({e}): a truncated or corrupt manifest; delete it and "
                           "rerun the collection (finished shards are checked against nothing then, so delete "
                           "the folder to be safe)") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT or manifest.get("version") != VERSION:
        raise DatasetError(f"{str(path)!r} is format {manifest.get('format')!r} version "
                           f"{manifest.get('version')!r}; this code reads {FORMAT!r} version {VERSION}")
    return manifest


def mjx_state(state) -> dict[str, np.ndarray]:
    """What a shard records of a batched MJX env state (host arrays) at each frame."""
    d = state.data
    return {"obs": state.obs, "qpos": d.qpos, "qvel": d.qvel, "mocap_pos": d.mocap_pos, "mocap_quat": d.mocap_quat}
