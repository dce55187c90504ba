"""``a2a fvd``: FVD of free-form generation and of continued denoising, methods x seen/unseen
MetaWorld tasks (paper Tables "FVD Scores with Free-form Generation" / "with Continued
Denoising": 1,000 videos per set over its 7 tasks).

For each set (the 7 seen tasks whose demos adapted the models, the 7 unseen ones), ``videos``
real clips are drawn from the demonstration dataset ``demos`` (the in-domain examples, evenly
over the set's tasks, as the in-domain trainer samples clips: ``a2a_jax.data.loaders.video_clips``):
``frames`` frames long for free-form generation (9: the planner's), ``continued.frames`` for
continued denoising (16, the paper's). Every method then makes one video per real clip, with
that clip's first frame and task prompt: free-form (x_T pure noise) and continued denoising
(the clip noised to ``continued.noise_level``); FVD compares each generated set with the real
one of the same length (I3D Kinetics-400 logits, :mod:`a2a_jax.models.i3d`, Fréchet distance in
float64).

Outputs under ``out_dir``: ``fvd.{json,csv,md}`` (one table per generation kind, rows Seen /
Unseen, columns the methods, as the paper), ``strips/<method>_<set>.png`` (rows: noised input,
continued-denoising result, ground truth, for ``strip_videos`` clips) and ``features/``: the I3D
features of each method's videos per kind and set and of each set's real clips, written atomically
when their cell is done; a rerun (``resume=true``) reuses the cells whose recorded settings match, so a
killed run loses at most the cells it was running.

The cells (``("real", set, frames)``: a set's real clips; ``(method, kind, set)``: a method's
videos) run as one grid over ``ray`` (:mod:`a2a_jax.grid`, docs/cluster.md): in this process by
default, or over Ray workers, a method's cells on one worker where possible (its models loaded
once). Each cell returns its features; this process alone writes them, the scores and the tables.

``i3d.checkpoint`` must be a local I3D file (``ports.i3d``); it is checked before any model is
loaded. ``i3d.random_init=true`` (tests, smoke runs) uses random weights and labels every
output "random-weight I3D: not comparable to published FVD".
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib
import time
from typing import Callable, Sequence

import jax
import numpy as np

from a2a_jax.config import ConfigError, setting, to_dict
from a2a_jax.diffusion.sampling import SamplerConfig
from a2a_jax.envs.metaworld.tasks import task_names
from a2a_jax.errors import MissingFileError
from a2a_jax.eval.fvd import fvd_from_features
from a2a_jax.eval.generate import ContinuedConfig, VideoGenerator
from a2a_jax.eval.plan_success import PlanMethod, has_checkpoint, large_missing, load_method
from a2a_jax.grid import Cell, CellCache, GridConfig, run_grid
from a2a_jax.models.i3d import I3D, MIN_FRAMES, I3DConfig, extract_features, feature_fn, init_i3d_params
from a2a_jax.pretrained import check_overrides
from a2a_jax.prompts import prompt_table
from a2a_jax.tables import markdown_table

SEEN = tuple(t for t, p in prompt_table().items() if p.domain == "metaworld" and p.seen)
UNSEEN = tuple(t for t, p in prompt_table().items() if p.domain == "metaworld" and not p.seen)
KINDS = ("freeform", "continued")
KIND_TITLES = {"freeform": "FVD with Free-form Generation", "continued": "FVD with Continued Denoising"}
RANDOM_I3D_NOTE = "random-weight I3D: not comparable to published FVD"


@dataclasses.dataclass(frozen=True)
class I3DLoadConfig:
    checkpoint: str = "checkpoints/i3d/rgb_imagenet.pt"  # pytorch-i3d state_dict or StyleGAN-V TorchScript
    random_init: bool = False  # tests / smoke runs only (outputs say so)
    model: I3DConfig = I3DConfig()
    batch_size: int = setting(16, min=1)  # videos per I3D call
    seed: int = 0  # seeds the random init (random_init only)


@dataclasses.dataclass(frozen=True)
class FvdConfig:
    methods: tuple[PlanMethod, ...] = (PlanMethod(),)  # table rows (eval-plan's methods[].*)
    demos: str = "outputs/demos/fvd"  # a2a collect dataset holding the seen and unseen tasks
    seen_tasks: tuple[str, ...] = setting(SEEN, choices=task_names)  # tasks of the seen set
    unseen_tasks: tuple[str, ...] = setting(UNSEEN, choices=task_names)  # tasks of the unseen set
    videos: int = setting(1000, min=1)  # per set, spread evenly over its tasks
    frames: int = setting(9, min=1)  # per free-form video: the real first frame + 8 generated (continued.frames: 16)
    kinds: tuple[str, ...] = setting(KINDS, choices=KINDS)  # free-form generation and / or continued denoising
    batch_size: int = setting(8, min=1)  # videos per sampler call
    codec: str = setting("animatediff", choices=("animatediff", "standin"))  # the large model's VAE, or standin
    large_overrides: dict = setting(default_factory=dict, check=check_overrides)  # as eval-plan's large_overrides
    sampler: SamplerConfig = SamplerConfig(guidance=None)
    continued: ContinuedConfig = ContinuedConfig()
    i3d: I3DLoadConfig = I3DLoadConfig()
    strip_videos: int = setting(2, min=0)  # videos per picture strip
    seed: int = 0  # seeds video selection and noise
    out_dir: str = "outputs/fvd"  # tables, features and strips
    resume: bool = True  # reuse the per-cell features already in out_dir
    # the feature cells over Ray workers (a2a_jax.grid, docs/cluster.md): e.g. ray.workers=2 on a 2-core CPU,
    # ray.gpus_per_cell=1 (one worker per GPU), ray.address=HOST:6379 (a cluster); default: in this process
    ray: GridConfig = GridConfig(workers=1)


# --------------------------------------------------------------------------------- checks


def validate(cfg: FvdConfig) -> None:
    """ConfigError for bad values; FileNotFoundError for a missing I3D checkpoint (before any model work)."""

    sets = {"seen": cfg.seen_tasks, "unseen": cfg.unseen_tasks}
    for name, tasks in sets.items():
        bad = [t for t in tasks if t not in task_names()]
        if bad:
            raise ConfigError(f"{name}_tasks: unknown task(s) {bad}; valid tasks: {task_names()}")
    if not any(sets.values()):
        raise ConfigError("seen_tasks and unseen_tasks are both empty")
    unknown = [k for k in cfg.kinds if k not in KINDS]
    if unknown or not cfg.kinds:
        raise ConfigError(f"kinds must be a non-empty subset of {KINDS}, got {list(cfg.kinds)}")
    names = [m.name for m in cfg.methods]
    if not names or len(set(names)) != len(names) or any(m.mode == "oracle" for m in cfg.methods):
        raise ConfigError(f"methods need distinct names and composition modes (no oracle), got {names}")
    if cfg.videos < 2 or cfg.batch_size < 1 or min(kind_frames(cfg).values()) < MIN_FRAMES:
        raise ConfigError(f"need videos >= 2, batch_size >= 1 and frames, continued.frames >= {MIN_FRAMES} (I3D); "
                          f"got {cfg.videos}, {cfg.batch_size}, {cfg.frames}, {cfg.continued.frames}")
    missing = []
    for m in cfg.methods:
        comp = m.composition()
        if comp.uses_small and not has_checkpoint(m.indomain):
            missing.append(f"method {m.name!r} ({m.mode}): in-domain run {m.indomain!r} has no checkpoint")
        gone = large_missing(m, cfg.large_overrides)
        if (comp.uses_large or cfg.codec == "animatediff") and gone:
            missing.append(f"method {m.name!r} ({m.mode}): large model {m.large_kind} {m.large!r} not found: missing {', '.join(gone)}")
    if missing:
        raise MissingFileError("fvd: missing checkpoints, nothing was run:\n  " + "\n  ".join(missing))
    if not cfg.i3d.random_init and not pathlib.Path(cfg.i3d.checkpoint).is_file():
        from ports.i3d import CHECKPOINT_HELP

        raise MissingFileError(f"I3D checkpoint {cfg.i3d.checkpoint!r} does not exist. {CHECKPOINT_HELP}")


# ------------------------------------------------------------------------------- real clips


def kind_frames(cfg: FvdConfig) -> dict[str, int]:
    """Video length of each configured kind: ``frames`` (free-form), ``continued.frames``."""
    return {k: cfg.frames if k == "freeform" else cfg.continued.frames for k in cfg.kinds}


def split_counts(total: int, parts: int) -> list[int]:
    """``total`` items over ``parts`` as evenly as possible (earlier parts take the remainder)."""
    return [total // parts + (i < total % parts) for i in range(parts)]


def real_clips(demos, tasks: Sequence[str], n: int, frames: int, seed: int) -> tuple[np.ndarray, list[str]]:
    """``n`` uint8 clips (n, frames, H, W, 3) over ``tasks`` (evenly) from a ``Demos`` dataset's
    successful episodes, and their task names; deterministic in ``seed``."""
    from a2a_jax.data.loaders import video_clips

    out, names = [], []
    for task, count in zip(tasks, split_counts(n, len(tasks))):
        if not count:
            continue
        batch = next(video_clips(demos.episodes([task], success_only=True), count, seed=seed, n_frames=frames))
        out.append(batch["video"])
        names += [task] * count
    return np.concatenate(out), names


# ------------------------------------------------------------------------------------ cells


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


class FeatureStore:
    """``features/<name>.npz`` holding ``features`` and the ``digest`` of the settings that made them."""

    def __init__(self, root: pathlib.Path, resume: bool):
        self.root, self.resume = root / "features", resume

    def get(self, name: str, digest: str) -> np.ndarray | None:
        path = self.root / f"{name}.npz"
        if not (self.resume and path.is_file()):
            return None
        with np.load(path, allow_pickle=False) as z:
            return z["features"] if str(z["digest"].reshape(-1)[0]) == digest else None  # write_npz stores 1-d

    def put(self, name: str, digest: str, features: np.ndarray) -> None:
        from a2a_jax.data.format import write_npz

        write_npz(self.root / f"{name}.npz", {"features": features, "digest": np.array(digest)})


def generate_videos(gen: VideoGenerator, kind: str, clips: np.ndarray, tasks: Sequence[str], batch_size: int,
                    key: jax.Array, log: Callable[[str], None] | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """All of one set's videos for ``kind`` (freeform | continued), ``batch_size`` at a time (the
    batch index folded into ``key``). Returns ``(videos, noised)`` (``noised`` for continued only)."""
    videos, noised = [], []
    t0 = time.perf_counter()
    for i, start in enumerate(range(0, len(clips), batch_size)):
        sl = slice(start, start + batch_size)
        k = jax.random.fold_in(key, i)
        if kind == "freeform":
            videos.append(gen.free_form(clips[sl, 0], tasks[sl], k))
        else:
            den, noi = gen.continued(clips[sl], tasks[sl], k)
            videos.append(den)
            noised.append(noi)
        if log is not None:
            done = min(start + batch_size, len(clips))
            log(f"{done}/{len(clips)} videos, {done / (time.perf_counter() - t0):.2f} videos/s")
    return np.concatenate(videos), (np.concatenate(noised) if noised else None)


def strip_image(noised: np.ndarray, result: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(K, T, H, W, 3) each -> one uint8 picture: per clip three rows (noised input,
    continued-denoising result, ground truth), frames left to right."""
    rows = []
    for n, r, g in zip(noised, result, truth):
        rows += [np.concatenate(list(v), axis=1) for v in (n, r, g)]
    return np.concatenate(rows, axis=0)


# ------------------------------------------------------------------------------------ table


def write_tables(table: dict, out: pathlib.Path, methods: Sequence[str], note: str = "") -> str:
    """``table[kind][method][set] = FVD`` -> fvd.json, fvd.csv, fvd.md (paper layout); returns the markdown."""
    from a2a_jax.data.format import atomic_file

    sets = [s for s in ("seen", "unseen") if any(s in table[k].get(m, {}) for k in table for m in methods)]
    md, csv = [], ["kind,set," + ",".join(methods)]
    cell = lambda v: "" if v is None else f"{v:.1f}"
    for kind, cols in table.items():
        rows = [[f"{KIND_TITLES[kind]} (MetaWorld)", *methods]]
        for s in sets:
            values = [cols.get(m, {}).get(s) for m in methods]
            rows.append([s.capitalize(), *map(cell, values)])
            csv.append(f"{kind},{s}," + ",".join(map(cell, values)))
        md.append(markdown_table(rows))
    text = "\n\n".join(md) + (f"\n\n({note})" if note else "") + "\n"
    for name, body in (("fvd.md", text), ("fvd.csv", "\n".join(csv) + "\n"),
                       ("fvd.json", json.dumps({"fvd": table, "note": note}, indent=1) + "\n")):
        with atomic_file(out / name) as f:
            f.write(body.encode())
    return text


def load_i3d_features(cfg: I3DLoadConfig):
    """The jitted I3D feature function of the configured checkpoint (or random weights)."""
    if cfg.random_init:
        model = I3D(cfg.model)
        return feature_fn(model, init_i3d_params(model, jax.random.key(cfg.seed)))
    from ports.i3d import load_i3d

    return feature_fn(*load_i3d(cfg.checkpoint, cfg.model))


# ------------------------------------------------------------------------------------ grid


def fvd_sets(cfg: FvdConfig) -> dict[str, tuple[str, ...]]:
    """The sets of the table and their tasks (``seen`` / ``unseen``; an empty one left out)."""
    return {s: tasks for s, tasks in (("seen", cfg.seen_tasks), ("unseen", cfg.unseen_tasks)) if tasks}


@dataclasses.dataclass(frozen=True)
class FeatureSet:
    """One ``features/<name>.npz`` of the table: the cell computing it and the digest of its settings."""

    cell: Cell
    name: str
    digest: str


def feature_sets(cfg: FvdConfig) -> list[FeatureSet]:
    """Every feature set of ``cfg``'s table: the real clips of each set and length (cells
    ``("real", set, frames)``), then each method's videos per kind and set (``(method, kind, set)``,
    a method's cells in one group: its models stay loaded)."""
    sets, lengths = fvd_sets(cfg), kind_frames(cfg)
    base = {"demos": cfg.demos, "videos": cfg.videos, "seed": cfg.seed,
            "i3d": to_dict(cfg.i3d), "tasks": {s: list(t) for s, t in sets.items()}}
    out = [FeatureSet(Cell(("real", s, n), real_cell, (cfg, s, n)), f"real_{s}_{n}f", _digest({**base, "frames": n}))
           for s in sets for n in sorted(set(lengths.values()))]
    for method in cfg.methods:
        for kind in cfg.kinds:
            n = lengths[kind]
            digest = _digest({**base, "frames": n, "method": to_dict(method), "kind": kind, "codec": cfg.codec,
                              "sampler": to_dict(cfg.sampler), "continued": to_dict(cfg.continued)})
            out += [FeatureSet(Cell((method.name, kind, s), generated_cell, (cfg, method, kind, s), group=method.name),
                               f"{kind}_{method.name}_{s}", digest) for s in sets]
    return out


def score_pairs(cfg: FvdConfig) -> dict[tuple, tuple]:
    """Each score's generated cell key -> the real cell key it is compared with, in table order."""
    sets, lengths = fvd_sets(cfg), kind_frames(cfg)
    return {(m.name, kind, s): ("real", s, lengths[kind]) for kind in cfg.kinds for m in cfg.methods for s in sets}


def fvd_table(cfg: FvdConfig, scores: dict[tuple, float]) -> dict:
    """``table[kind][method][set] = FVD`` of the scores in (keyed as :func:`score_pairs`), in table order."""
    table = {k: {} for k in cfg.kinds}
    for method, kind, s in score_pairs(cfg):
        if (method, kind, s) in scores:
            table[kind].setdefault(method, {})[s] = scores[method, kind, s]
    return table


_I3D = CellCache()  # this process's I3D feature function of one I3DLoadConfig
_CLIPS = CellCache()  # the real clips of the last (set, frames) a cell of this process read
_GENERATOR = CellCache()  # the VideoGenerator of the last (method, frames): one model copy in memory at a time


def set_clips(cfg: FvdConfig, s: str, n: int) -> tuple[np.ndarray, list[str]]:
    """Set ``s``'s real clips (videos, n, H, W, 3) uint8 and their tasks (this process's copy)."""
    from a2a_jax.data.loaders import Demos

    return _CLIPS.get((cfg, s, n), lambda: real_clips(Demos(cfg.demos), fvd_sets(cfg)[s], cfg.videos, n, cfg.seed))


def real_cell(cfg: FvdConfig, s: str, n: int, log: Callable[[str], None]) -> np.ndarray:
    """One ``("real", set, frames)`` cell, wherever it runs: the I3D features (videos, D) of the set's real clips."""
    clips, tasks = set_clips(cfg, s, n)
    log(f"[fvd] real {s}: {len(tasks)} clips of {n} frames over {list(fvd_sets(cfg)[s])}")
    return extract_features(_I3D.get(cfg.i3d, lambda: load_i3d_features(cfg.i3d)), clips, cfg.i3d.batch_size)


def generated_cell(cfg: FvdConfig, method: PlanMethod, kind: str, s: str, log: Callable[[str], None]) -> np.ndarray:
    """One ``(method, kind, set)`` cell, wherever it runs: the I3D features (videos, D) of the method's
    videos, one per real clip of the set; continued denoising writes the set's picture strip."""
    from imageio.v2 import imwrite

    n = kind_frames(cfg)[kind]
    clips, tasks = set_clips(cfg, s, n)
    gen = _GENERATOR.get((cfg, method, n), lambda: VideoGenerator(method.composition(), *_models(cfg, method, n - 1),
                                                                  cfg.sampler, cfg.continued))
    key = jax.random.fold_in(jax.random.key(cfg.seed), KINDS.index(kind))
    videos, noised = generate_videos(gen, kind, clips, tasks, cfg.batch_size, key,
                                     lambda m: log(f"[fvd] {method.name} {kind} {s}: {m}"))
    if noised is not None and cfg.strip_videos > 0:
        k, strips = cfg.strip_videos, pathlib.Path(cfg.out_dir) / "strips"
        strips.mkdir(exist_ok=True)
        imwrite(strips / f"{method.name}_{s}.png", strip_image(noised[:k], videos[:k], clips[:k]))
    return extract_features(_I3D.get(cfg.i3d, lambda: load_i3d_features(cfg.i3d)), videos, cfg.i3d.batch_size)


def release_fvd_cells() -> None:
    """Drops this process's I3D, real clips and generator once its grid is done."""
    for cache in (_I3D, _CLIPS, _GENERATOR):
        cache.clear()


def run_fvd(cfg: FvdConfig, log: Callable[[str], None] = print) -> dict:
    """Every method x kind x set (see the module docstring) as a grid of feature cells
    (:func:`feature_sets`, :mod:`a2a_jax.grid`, ``cfg.ray``); the features and tables are written
    here as each cell ends. Returns ``table[kind][method][set]``."""
    validate(cfg)
    from a2a_jax.data.loaders import Demos

    out = pathlib.Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    Demos(cfg.demos)  # its manifest checked before any cell
    store = FeatureStore(out, cfg.resume)
    note = RANDOM_I3D_NOTE if cfg.i3d.random_init else ""
    names, pairs = [m.name for m in cfg.methods], score_pairs(cfg)
    todo, features, scores = {}, {}, {}
    for f in feature_sets(cfg):
        kept = store.get(f.name, f.digest)
        if kept is None:
            todo[f.cell.key] = f
        else:
            features[f.cell.key] = kept

    def add_scores() -> None:  # every score whose two feature sets are in, once
        for gen, real in pairs.items():
            if gen not in scores and gen in features and real in features:
                scores[gen] = fvd_from_features(features[real], features[gen])

    def on_done(cell: Cell, feats: np.ndarray) -> dict:
        f = todo[cell.key]
        store.put(f.name, f.digest, feats)
        features[cell.key] = feats
        add_scores()
        write_tables(fvd_table(cfg, scores), out, names, note)
        return {"FVD": round(scores[cell.key], 2)} if cell.key in scores else {}

    add_scores()
    try:
        run_grid([f.cell for f in todo.values()], cfg.ray, on_done, tag="fvd", log=log, done_before=len(features))
    finally:
        release_fvd_cells()
    table = fvd_table(cfg, scores)
    log(write_tables(table, out, names, note))
    return table


def _models(cfg: FvdConfig, method: PlanMethod, frames: int):
    """(small, large, codec) of a method generating ``frames`` frames, loaded as eval-plan loads them."""
    from a2a_jax.eval.plan_success import EvalPlanConfig

    plan_cfg = EvalPlanConfig(methods=(method,), codec=cfg.codec, large_overrides=cfg.large_overrides)
    models = load_method(plan_cfg, method, frames=frames)
    return models.get("small"), models.get("large"), models["codec"]
