"""Policy discrimination (paper appendix): an offline grid search over Video-TADPoLe's context
window, stride and noise level, ranking an expert video above a poor one by the mean per-step
TADPoLe reward of the adapted video model. ``a2a discriminate [config=NAME] [key=value ...]``.

Margin of a setting = mean reward of the expert video − mean reward of the poor video (per step,
success bonus off: it would leak the ground truth), averaged over ``repeats`` draws of the source
noise at exactly that noise level. A setting ranks correctly when its margin is positive.

Videos: ``videos=PATH.npz`` with uint8 ``expert`` and ``poor`` arrays (T, H, W, 3) (any domain), or
(MetaWorld, ``videos=""``) MJX rollouts of the task's scripted expert and of a jittery
non-task policy, rendered as the supervision run renders frames.

The settings are the cells of one grid over ``ray`` (:mod:`a2a_jax.grid`, docs/cluster.md), keyed
``(mode, task, context window, stride, noise level)``: in this process by default, or over Ray
workers, each loading the model and encoding the videos once. The videos are made here; this
process alone writes the table.
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from a2a_jax.config import ConfigError, setting
from a2a_jax.envs.registry import env_tasks
from a2a_jax.grid import Cell, CellCache, GridConfig, run_grid
from a2a_jax.rewards.source import RewardConfig
from a2a_jax.rewards.tadpole import RewardModel, TadpoleConfig, episode_noise, tadpole_rewards, window_ends
from a2a_jax.tables import markdown_table


@dataclasses.dataclass(frozen=True)
class DiscriminateConfig:
    task: str = setting("door-open", choices=env_tasks)  # MetaWorld task of the expert and poor videos
    reward: RewardConfig = RewardConfig(source="tadpole")
    context_windows: tuple[int, ...] = setting((4, 8), min=1)  # context windows of the grid
    strides: tuple[int, ...] = setting((1, 2, 4), min=1)  # strides of the grid
    noise_levels: tuple[int, ...] = setting((300, 400, 500, 600, 700, 800), min=0)  # noise levels of the grid
    repeats: int = setting(4, min=1)  # noise draws per cell
    videos: str = ""  # .npz with uint8 "expert" and "poor" (T, H, W, 3); "" = MetaWorld MJX rollouts
    video_steps: int = setting(100, min=1)  # env steps of the rollouts
    seed: int = 0  # seeds rollouts and noise
    out: str = "outputs/discriminate.md"  # markdown table written
    # the settings over Ray workers (a2a_jax.grid, docs/cluster.md): e.g. ray.workers=2 on a 2-core CPU,
    # ray.gpus_per_cell=1 (one worker per GPU), ray.address=HOST:6379 (a cluster); default: in this process
    ray: GridConfig = GridConfig(workers=1)


@dataclasses.dataclass(frozen=True)
class Setting:
    context_window: int
    stride: int
    noise_level: int


def mean_reward(model: RewardModel, cfg: TadpoleConfig, latents: jax.Array, key: jax.Array, repeats: int) -> float:
    """Mean per-step reward of one video's latents (T, h, w, 4) at exactly ``cfg.noise_level``."""
    length = latents.shape[0] - 1
    n_windows = len(window_ends(length, cfg.context_window, cfg.stride))
    total = 0.0
    for r in range(repeats):
        _, noise = episode_noise(cfg, jax.random.fold_in(key, r), 1, n_windows, latents.shape[1:])
        t = jnp.full((1,), cfg.noise_level, jnp.int32)
        rewards = tadpole_rewards(model, cfg, latents[None], jnp.zeros((1, length)), t, noise)
        total += float(jnp.mean(rewards))
    return total / repeats


def setting_row(model: RewardModel, base: TadpoleConfig, expert: jax.Array, poor: jax.Array, s: Setting,
                key: jax.Array, repeats: int) -> dict | None:
    """One setting's row: expert and poor mean rewards (the same noise draws of ``key`` for both)
    and their margin; None where the model cannot score it (a window size other than the
    in-domain model's frame count, or longer than a video)."""
    if (model.frames is not None and s.context_window != model.frames) or \
            s.context_window - 1 > min(expert.shape[0], poor.shape[0]) - 1:
        return None
    cfg = dataclasses.replace(base, context_window=s.context_window, stride=s.stride, noise_level=s.noise_level,
                              noise_range=1, sparse_scale=0.0)
    e, p = mean_reward(model, cfg, expert, key, repeats), mean_reward(model, cfg, poor, key, repeats)
    return {**dataclasses.asdict(s), "expert": e, "poor": p, "margin": e - p}


def discrimination_grid(model: RewardModel, base: TadpoleConfig, expert: jax.Array, poor: jax.Array,
                        settings: Sequence[Setting], key: jax.Array, repeats: int = 4) -> list[dict]:
    """One row per setting (:func:`setting_row`, setting i drawing its noise from ``fold_in(key, i)``);
    settings the model cannot score are left out."""
    rows = [setting_row(model, base, expert, poor, s, jax.random.fold_in(key, i), repeats) for i, s in enumerate(settings)]
    rows = [r for r in rows if r is not None]
    if not rows:
        raise ValueError(f"no setting of the grid can be scored (model frames {model.frames}, videos of "
                         f"{expert.shape[0]} and {poor.shape[0]} frames)")
    return rows


def grid_table(rows: Sequence[dict]) -> str:
    """Markdown table, best margin first."""
    header = ["context", "stride", "noise level", "expert reward", "poor reward", "margin", "expert ranked first"]
    body = [[str(r["context_window"]), str(r["stride"]), str(r["noise_level"]), f"{r['expert']:.3f}",
             f"{r['poor']:.3f}", f"{r['margin']:+.3f}", "yes" if r["margin"] > 0 else "no"]
            for r in sorted(rows, key=lambda r: -r["margin"])]
    return markdown_table([header] + body)


def rollout_videos(cfg: DiscriminateConfig) -> tuple[np.ndarray, np.ndarray]:
    """MetaWorld: (expert, poor) uint8 (T+1, H, W, 3) from MJX rollouts of one init."""
    from a2a_jax.envs.demo import render_trace
    from a2a_jax.envs.metaworld.env import make_env
    from a2a_jax.envs.metaworld.rollout import expert_policy, rollout
    from a2a_jax.envs.names import parse_task
    from a2a_jax.rewards.source import frame_render_config

    name = parse_task(cfg.task)
    if name.suite != "metaworld":
        raise ValueError(f"task {cfg.task!r}: rollout videos exist for MetaWorld only; pass videos=PATH.npz")
    task = name.task
    env = make_env(task)
    state0 = env.reset(jax.random.key(cfg.seed), 1)
    render = frame_render_config(cfg.reward.frames, env)
    videos = []
    for policy in (expert_policy(task), jittery_policy):
        _, trace = rollout(env, policy, state0, cfg.video_steps)
        videos.append(render_trace(env, state0, trace, render)[:, 0])
    return videos[0], videos[1]


def jittery_policy(state) -> jax.Array:
    """A poor, non-task policy: deterministic sinusoidal jitter (B, 4) of every action dim."""
    t = state.steps.astype(jnp.float32)[:, None]
    return jnp.sin(t * jnp.array([1.3, 2.1, 0.7, 3.3]) + jnp.array([0.0, 1.0, 2.0, 3.0]))


def load_videos(path: str) -> tuple[np.ndarray, np.ndarray]:
    with np.load(path) as f:
        missing = {"expert", "poor"} - set(f.files)
        if missing:
            raise ValueError(f"{path} lacks {sorted(missing)} (has {f.files})")
        expert, poor = f["expert"], f["poor"]
    for name, v in (("expert", expert), ("poor", poor)):
        if v.dtype != np.uint8 or v.ndim != 4 or v.shape[-1] != 3:
            raise ValueError(f"{path}: {name} must be uint8 (T, H, W, 3), got {v.dtype} {v.shape}")
    return expert, poor


def grid_settings(cfg: DiscriminateConfig) -> list[Setting]:
    """The grid's settings: context windows x strides x noise levels."""
    return [Setting(c, s, n) for c in cfg.context_windows for s in cfg.strides for n in cfg.noise_levels]


def scored_latents(cfg: DiscriminateConfig, source, videos: tuple[np.ndarray, np.ndarray]):
    """``(reward model, expert latents, poor latents)``: ``source`` (default: loaded from ``cfg.reward``)
    and both videos (T, H, W, 3) encoded by it to (T, h, w, 4), 16 frames at a time."""
    from a2a_jax.rewards.source import reward_source_from_config

    source = source or reward_source_from_config(cfg.reward, cfg.task)
    encode = lambda video: jnp.concatenate([source.encode(video[i:i + 16]) for i in range(0, len(video), 16)])
    return source.model, encode(videos[0]), encode(videos[1])


_SCORED = CellCache()  # this process's scored_latents of one config: the model loaded, the videos encoded once


def setting_cell(cfg: DiscriminateConfig, source, videos: tuple[np.ndarray, np.ndarray], index: int,
                 log: Callable[[str], None]) -> dict | None:
    """One cell, the grid's setting ``index``, wherever it runs: its row, or None where the model cannot
    score it. Setting i draws its noise from ``fold_in(key(seed), i)``, as :func:`discrimination_grid`."""
    model, expert, poor = _SCORED.get(cfg, lambda: scored_latents(cfg, source, videos))
    return setting_row(model, cfg.reward.tadpole, expert, poor, grid_settings(cfg)[index],
                       jax.random.fold_in(jax.random.key(cfg.seed), index), cfg.repeats)


def discriminate(cfg: DiscriminateConfig, source=None, log: Callable[[str], None] = print) -> list[dict]:
    """The videos, then one cell per setting (key ``(mode, task, context window, stride, noise
    level)``) as a grid over ``cfg.ray`` (:mod:`a2a_jax.grid`; the model, ``cfg.reward`` in any
    adaptation mode or ``source``, loaded once per process); writes the table here. Returns the
    rows of the settings the model can score, in grid order."""
    videos = load_videos(cfg.videos) if cfg.videos else rollout_videos(cfg)
    mode = cfg.reward.composition.mode
    cells = [Cell((mode, cfg.task, s.context_window, s.stride, s.noise_level), setting_cell, (cfg, source, videos, i),
                  group=mode) for i, s in enumerate(grid_settings(cfg))]
    rows: dict[tuple, dict | None] = {}

    def on_done(cell: Cell, row: dict | None) -> dict:
        rows[cell.key] = row
        return {"margin": round(row["margin"], 3)} if row else {"skipped": "not scorable"}

    try:
        run_grid(cells, cfg.ray, on_done, tag="discriminate", log=log)
    finally:
        _SCORED.clear()
    scored = [rows[c.key] for c in cells if rows[c.key] is not None]
    if not scored:
        raise ConfigError(f"no setting of the grid can be scored: context_windows {list(cfg.context_windows)} against "
                          f"videos of {len(videos[0])} and {len(videos[1])} frames (an in-domain model scores only "
                          "its own frame count)")
    table = grid_table(scored)
    out = pathlib.Path(cfg.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(f"# Policy discrimination: {cfg.task}, {cfg.reward.composition.mode}\n\n{table}\n")
    log(table)
    log(f"[discriminate] {sum(r['margin'] > 0 for r in scored)}/{len(scored)} settings rank the expert first; "
        f"table: {out}")
    return scored
