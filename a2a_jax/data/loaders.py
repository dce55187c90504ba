"""Training batches from a demonstration dataset (:mod:`a2a_jax.data.format`), on the host:

* :func:`video_clips`: 1 conditioning frame + 8 future frames per clip, sampled as AVDC's
  ``SequentialDatasetv2`` does, with the task's in-domain and AnimateDiff prompts;
* :func:`idm_pairs`: (frame_t, frame_t+1, action_t) for the inverse dynamics model;
* :func:`dreambooth_stills`: 20 non-consecutive frames of one environment with its DreamBooth
  identifier prompt.

Batches are drawn epoch by epoch (every clip start episode / transition once per epoch, in a
seeded random order), so the same seed gives the same batches.

    demos = Demos("outputs/demos/expert")
    eps = demos.episodes(tasks=["door-close"])
    batch = next(video_clips(eps, batch_size=4))   # batch["video"]: uint8 (4, 9, H, W, 3)
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Iterator, Sequence

import numpy as np

from a2a_jax.data.format import DatasetError, read_manifest, read_shard


@dataclasses.dataclass(frozen=True)
class Episodes:
    """E episodes padded (zeros) to the longest, T env steps:

    frames uint8 (E, T+1, H, W, 3), actions float32 (E, T, A), rewards (E, T), success bool
    (E, T), length int32 (E,) (steps; frames 0..length valid), task / policy (E,) str, and
    ``prompts``: task -> {"in_domain", "animatediff", "identifier", ...}.
    """

    frames: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    success: np.ndarray
    length: np.ndarray
    task: np.ndarray
    policy: np.ndarray
    prompts: dict

    def __len__(self) -> int:
        return len(self.length)


def _pad_cat(arrays: list[np.ndarray], size: int) -> np.ndarray:
    """Concatenates along axis 0 arrays (E_i, T_i, ...) zero-padded on axis 1 to ``size``."""
    out = np.zeros((sum(len(a) for a in arrays), size) + arrays[0].shape[2:], arrays[0].dtype)
    start = 0
    for a in arrays:
        out[start:start + len(a), : a.shape[1]] = a
        start += len(a)
    return out


class Demos:
    """A collected dataset, opened from its folder (manifest read and checked; shards are read,
    checksum verified, when :meth:`episodes` asks for them)."""

    def __init__(self, root: str | pathlib.Path):
        self.root = pathlib.Path(root)
        self.manifest = read_manifest(self.root)
        if not self.manifest["complete"]:
            raise DatasetError(f"dataset {str(self.root)!r} is incomplete ({len(self.manifest['shards'])} of "
                               f"{self.manifest['expected_shards']} shards); rerun its collection to finish it")

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(self.manifest["config"]["tasks"])

    @property
    def policies(self) -> tuple[str, ...]:
        return tuple(p["name"] for p in self.manifest["config"]["policies"])

    def _check(self, what: str, asked: Sequence[str], held: tuple[str, ...]) -> None:
        missing = [a for a in asked if a not in held]
        if missing:
            raise DatasetError(f"dataset {str(self.root)!r} holds no {what} {missing}; it holds {list(held)}")

    def episodes(self, tasks: Sequence[str] | None = None, policies: Sequence[str] | None = None,
                 success_only: bool = False) -> Episodes:
        """The episodes of ``tasks`` (default all) under ``policies`` (default all), in memory
        (the paper's 25 x 7 set at 512 px is ~18 GB of frames); with ``success_only``, only
        those that reached success."""
        tasks = self.tasks if tasks is None else tuple(tasks)
        policies = self.policies if policies is None else tuple(policies)
        self._check("task", tasks, self.tasks)
        self._check("policy", policies, self.policies)
        entries = [e for e in self.manifest["shards"] if e["task"] in tasks and e["policy"] in policies]
        shards = [read_shard(self.root, e) for e in entries]
        if success_only:
            shards = [{k: v[s["success"].any(1)] for k, v in s.items()} for s in shards]
        steps = max(s["actions"].shape[1] for s in shards)
        label = lambda key: np.concatenate([np.full(len(s["length"]), e[key]) for e, s in zip(entries, shards)])
        return Episodes(
            frames=_pad_cat([s["frames"] for s in shards], steps + 1),
            actions=_pad_cat([s["actions"] for s in shards], steps),
            rewards=_pad_cat([s["rewards"] for s in shards], steps),
            success=_pad_cat([s["success"] for s in shards], steps),
            length=np.concatenate([s["length"] for s in shards]),
            task=label("task"), policy=label("policy"),
            prompts={t: self.manifest["prompts"][t] for t in tasks})


def _index_batches(rng: np.random.Generator, n: int, batch_size: int) -> Iterator[np.ndarray]:
    """Endless (batch_size,) index batches over range(n), one random permutation per epoch."""
    if n < 1 or batch_size < 1:
        raise ValueError(f"need at least one item and batch_size >= 1, got {n} items, batch_size {batch_size}")
    buf = np.empty(0, np.int64)
    while True:
        while buf.size < batch_size:
            buf = np.concatenate([buf, rng.permutation(n)])
        yield buf[:batch_size]
        buf = buf[batch_size:]


def clip_frame_indices(rng: np.random.Generator, length: np.ndarray, n_frames: int = 9,
                       stride: int | None = None) -> np.ndarray:
    """(B, n_frames) frame indices of clips of episodes with ``length`` (B,) steps, as AVDC's
    ``SequentialDatasetv2``: a start uniform over the episode's frames, then ``stride`` frames
    apart (past the end: the last frame), or, with ``stride`` None, ``n_frames`` spread evenly
    from the start to the last frame."""
    if n_frames < 2 or (stride is not None and stride < 1):
        raise ValueError(f"need n_frames >= 2 and stride >= 1 or None, got {n_frames}, {stride}")
    last = np.asarray(length)[:, None]  # index of the last valid frame
    start = rng.integers(0, last + 1)  # (B, 1)
    k = np.arange(n_frames)[None]
    if stride is None:
        return start + k * (last - start) // (n_frames - 1)
    return np.minimum(start + k * stride, last)


def video_clips(episodes: Episodes, batch_size: int, seed: int = 0, n_frames: int = 9,
                stride: int | None = None) -> Iterator[dict]:
    """Endless batches: ``video`` uint8 (B, n_frames, H, W, 3) (frame 0 conditions, the rest are
    predicted), ``in_domain`` / ``animatediff`` prompts and ``task`` (B,) str, ``episode``
    (B,) and ``index`` (B, n_frames) where the frames came from."""
    rng = np.random.default_rng(seed)
    for ep in _index_batches(rng, len(episodes), batch_size):
        index = clip_frame_indices(rng, episodes.length[ep], n_frames, stride)
        task = episodes.task[ep]
        yield {"video": episodes.frames[ep[:, None], index], "task": task, "episode": ep, "index": index,
               "in_domain": np.array([episodes.prompts[t]["in_domain"] for t in task]),
               "animatediff": np.array([episodes.prompts[t]["animatediff"] for t in task])}


def idm_pairs(episodes: Episodes, batch_size: int, seed: int = 0) -> Iterator[dict]:
    """Endless batches of transitions: ``frame``, ``next_frame`` uint8 (B, H, W, 3), ``action``
    (B, A) taking one to the other, ``episode`` and ``step`` (B,)."""
    ep_of, step_of = np.nonzero(np.arange(episodes.actions.shape[1])[None] < episodes.length[:, None])
    rng = np.random.default_rng(seed)
    for i in _index_batches(rng, len(ep_of), batch_size):
        e, t = ep_of[i], step_of[i]
        yield {"frame": episodes.frames[e, t], "next_frame": episodes.frames[e, t + 1],
               "action": episodes.actions[e, t], "episode": e, "step": t}


def dreambooth_stills(episodes: Episodes, n: int = 20, seed: int = 0, min_gap: int = 10) -> dict:
    """``n`` still frames for subject customization: episodes taken round-robin in a seeded
    random order, a random frame of each, never within ``min_gap`` frames of another still of
    the same episode. Returns ``images`` uint8 (n, H, W, 3), ``prompt`` (the environment's
    DreamBooth identifier), ``episode`` and ``frame`` (n,)."""
    identifiers = sorted({episodes.prompts[t]["identifier"] for t in set(episodes.task)})
    if len(identifiers) != 1:
        raise DatasetError(f"stills are per environment, but these episodes span identifiers {identifiers}")
    if min_gap < 2:
        raise ValueError(f"min_gap must be >= 2 (non-consecutive frames), got {min_gap}")
    rng = np.random.default_rng(seed)
    chosen: dict[int, list[int]] = {}
    picks: list[tuple[int, int]] = []
    open_eps = list(rng.permutation(len(episodes)))
    while len(picks) < n and open_eps:
        for e in list(open_eps):
            frames = np.arange(episodes.length[e] + 1)
            taken = np.asarray(chosen.get(e, []))
            free = frames[(np.abs(frames[:, None] - taken[None]) >= min_gap).all(1)] if taken.size else frames
            if not free.size:
                open_eps.remove(e)
                continue
            t = int(rng.choice(free))
            chosen.setdefault(e, []).append(t)
            picks.append((int(e), t))
            if len(picks) == n:
                break
    if len(picks) < n:
        raise DatasetError(f"only {len(picks)} stills at least {min_gap} frames apart fit these "
                           f"{len(episodes)} episodes; asked for {n}")
    ep, frame = np.array(picks).T
    return {"images": episodes.frames[ep, frame], "prompt": identifiers[0], "episode": ep, "frame": frame}
