"""Policy supervision: ``a2a supervise [config=NAME] [key=value ...]`` trains a TD-MPC policy on a
task with a reward source — the env's ground-truth reward, or Video-TADPoLe rewards of a video
model in any adaptation mode — evaluates it, and prints the paper's table.

One training round = N parallel episodes (``n_envs``) of ``episode_length`` agent steps, each
agent step ``action_repeat`` env steps (official MetaWorld: 200 steps, repeat 2; DMC: repeat 2).
Rewards are computed once the round's episodes are complete (TADPoLe windows of the whole
episode batch in a few model calls), the episodes enter the replay buffer, then TD-MPC does one
update per collected agent step (the first time, after ``seed_steps`` random-action steps, all of
them at once, as the official loop). ``train_steps`` counts agent steps (the official ``step``;
the paper's 700k MetaWorld / 2M DMC).

Evaluation (every ``eval_every`` agent steps and at the end): ``eval_episodes`` episodes in
parallel, planning without exploration noise; MetaWorld success = success at the last step (the
official ``info['success']``), DMC = ground-truth return. The final evaluation writes GIFs of
``gif_episodes`` rollouts. ``a2a supervise`` prints the paper's table over ``seeds``
(:mod:`a2a_jax.eval.rl_tables`: mean ± sample std). The reward source (ground truth or TADPoLe
of any adaptation mode, and its prior strength) is :mod:`a2a_jax.rewards.source`.

Outputs, per task and seed, under ``out_dir/<task>/<method>/seed_<k>``: ``config.yaml``,
``checkpoints/<agent step>`` (orbax, atomic, with its sha256 in ``checksums.json``: agent,
optimizer states, replay buffer, progress; ``ckpt_every`` rounds), ``metrics.jsonl`` (one row per
round; rows past the restored checkpoint are dropped on resume), ``eval.jsonl``,
``rollout_<step>.gif``, ``result.json``. ``resume=true`` continues a killed run bit-exactly from
the newest checkpoint that verifies: every random draw of round r comes from ``fold_in(seed, r)``.
A run holds its folder's lock (:mod:`a2a_jax.run_folder`; the resume rule: :mod:`a2a_jax.checkpoints`; the NaN stop: :mod:`a2a_jax.train_loop`).

``devices=N`` (0: all) runs data parallel on N devices (:mod:`a2a_jax.parallel`): the envs of a
round and of an evaluation are split over them, TD-MPC plans each device's envs there, TADPoLe
scores each device's episodes there (a torch model as one replica per device), and every
update splits its batch over them with the agent and replay buffer replicated (gradients
averaged by XLA). ``n_envs``, ``eval_episodes`` and ``tdmpc.batch_size`` must be multiples of N;
the result equals one device's within float tolerance.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import time
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh

from a2a_jax.checkpoints import Checkpoints, resume
from a2a_jax.config import ConfigError, setting
from a2a_jax.envs.base import BackendConfig, first_env
from a2a_jax.envs.names import parse_task
from a2a_jax.envs.registry import make_task_env, rl_tasks
from a2a_jax.envs.wrappers import action_repeat
from a2a_jax.grid import Cell, CellCache, GridConfig, run_grid
from a2a_jax.parallel import check_divisible, device_mesh, replicate, shard_batch
from a2a_jax.progress import Progress
from a2a_jax.rewards.source import RewardConfig, RewardSource, frame_render_config, reward_source_from_config
from a2a_jax.rewards.tadpole import TadpoleConfig, episode_rewards, resolve_noise_level
from a2a_jax.rl import tdmpc
from a2a_jax.run_folder import atomic_write_text, jsonl_append, jsonl_keep, output_lock
from a2a_jax.train_loop import Hooks, train_loop


@dataclasses.dataclass(frozen=True)
class SuperviseConfig:
    tasks: tuple[str, ...] = setting(("door-open",), choices=rl_tasks)  # tasks trained on, one agent per task and seed
    seeds: tuple[int, ...] = (1, 2, 3)  # one run per seed
    tdmpc: tdmpc.TDMPCConfig = tdmpc.TDMPCConfig()
    reward: RewardConfig = RewardConfig()
    physics: BackendConfig = BackendConfig()  # the env's physics engine (auto: C MuJoCo on CPU, MJX on accelerators)
    n_envs: int = setting(1, min=1)  # envs stepped together
    episode_length: int = setting(200, min=1)  # episode length (agent steps)
    action_repeat: int = setting(2, min=1)  # env steps per agent step
    train_steps: int = setting(700_000, min=1)  # training length (agent steps)
    max_buffer_size: int = setting(1_000_000, min=1)  # replay capacity (agent steps)
    eval_every: int = setting(20_000, min=1)  # agent steps between evaluations
    eval_episodes: int = setting(30, min=1)  # episodes per evaluation
    gif_episodes: int = setting(1, min=0)  # evaluation episodes drawn into a GIF
    gif_size: int = setting(128, min=1)  # GIF frame size (px)
    out_dir: str = "runs/supervise"  # runs: <out_dir>/<task>/<method>/seed_<n>
    resume: bool = False  # continue every run from its newest checkpoint
    ckpt_every: int = setting(10, min=1)  # rounds between checkpoints
    keep_checkpoints: int = setting(2, min=1)  # newest checkpoints kept
    devices: int = setting(1, min=0)  # data parallel over this many devices (0: all; see the module docstring)
    # the (task, seed) runs over Ray workers (a2a_jax.grid, docs/cluster.md): e.g. ray.workers=0 ray.gpus_per_cell=1
    # (one run per GPU), ray.address=HOST:6379 (a cluster); default: one after another in this process
    ray: GridConfig = GridConfig(workers=1)

    def __post_init__(self):
        if self.n_envs < 1 or self.episode_length <= self.tdmpc.horizon or self.action_repeat < 1:
            raise ConfigError(f"need n_envs >= 1, episode_length > horizon, action_repeat >= 1; got "
                             f"{self.n_envs}, {self.episode_length}, {self.action_repeat}")

    def mesh(self) -> Mesh:
        """The device mesh of ``devices``, after checking that every batch splits over it."""
        mesh = device_mesh(self.devices)
        for what, size in (("n_envs", self.n_envs), ("eval_episodes", self.eval_episodes),
                           ("tdmpc.batch_size", self.tdmpc.batch_size)):
            check_divisible(size, mesh, what)
        return mesh

    @property
    def steps_per_round(self) -> int:
        return self.n_envs * self.episode_length

    @property
    def buffer_capacity(self) -> int:
        return min(self.max_buffer_size, self.rounds * self.steps_per_round)

    @property
    def rounds(self) -> int:
        return math.ceil(self.train_steps / self.steps_per_round)


# ------------------------------------------------------------------------------- episodes


def run_episodes(env, told: tdmpc.TOLD, params, key, *, n_envs: int, length: int, repeat: int, step: int,
                 eval_mode: bool, random_actions: bool = False, frame_fn: Callable | None = None,
                 gif_envs: int = 0, gif_config=None, mesh: Mesh | None = None) -> dict[str, Any]:
    """N episodes with the planner (or uniform random actions), the envs split over ``mesh``
    (default: one device; ``params`` replicated on it). Returns ``obs`` (N, L+1, D),
    ``action`` (N, L, A), ``reward`` (N, L) ground truth, ``success`` (N, L), and ``latents``
    (N, L+1, h, w, 4) when ``frame_fn(state)`` is given, ``gif`` (L+1, g, H, W, 3) for ``gif_envs``."""
    adim = told.action_dim
    mesh = mesh if mesh is not None else device_mesh(1)
    k_reset, k_plan, k_rand = jax.random.split(key, 3)
    state = shard_batch(env.reset(k_reset, n_envs), mesh)
    horizon = tdmpc.planning_horizon(told.cfg, step)
    prev_mean = shard_batch(jnp.zeros((n_envs, told.cfg.horizon, adim)), mesh)
    obs, actions, rewards, success, latents, gif = [state.obs], [], [], [], [], []
    if frame_fn is not None:
        latents.append(frame_fn(state))
    if gif_envs:
        gif.append(env.render(first_env(state, gif_envs), gif_config))
    for t in range(length):
        if random_actions:
            action = jax.random.uniform(jax.random.fold_in(k_rand, t), (n_envs, adim), minval=-1.0, maxval=1.0)
            action = shard_batch(action, mesh)
        else:
            action, prev_mean = tdmpc.plan(told, params, state.obs, prev_mean, jnp.bool_(t == 0), step,
                                           jax.random.fold_in(k_plan, t), horizon=horizon, eval_mode=eval_mode)
        state = action_repeat(env, repeat).step(state, action)
        reward, succ = state.reward, state.success.astype(jnp.float32)
        obs.append(state.obs)
        actions.append(jnp.clip(action, -1.0, 1.0))
        rewards.append(reward)
        success.append(succ)
        if frame_fn is not None:
            latents.append(frame_fn(state))
        if gif_envs:
            gif.append(env.render(first_env(state, gif_envs), gif_config))
    out = {"obs": jnp.stack(obs, 1), "action": jnp.stack(actions, 1), "reward": jnp.stack(rewards, 1),
           "success": jnp.stack(success, 1)}
    if frame_fn is not None:
        out["latents"] = jnp.stack(latents, 1)
    if gif_envs:
        out["gif"] = np.stack(gif)
    return out


def evaluate(cfg: SuperviseConfig, parts: RunParts, params, key, step: int, gif_envs: int = 0) -> dict[str, Any]:
    """Success rate (%) at the last step, success at any step (%), mean ground-truth return of
    ``cfg.eval_episodes`` planned episodes; ``gif`` (L+1, g, H, W, 3) of the first ``gif_envs``."""
    ep = run_episodes(parts.env, parts.told, params, key, n_envs=cfg.eval_episodes, length=cfg.episode_length,
                      repeat=cfg.action_repeat, step=step, eval_mode=True, gif_envs=gif_envs,
                      gif_config=parts.gif_config, mesh=parts.mesh)
    success = np.asarray(ep["success"])
    out = {"step": step, "success_rate": 100.0 * float(success[:, -1].mean()),
           "success_any": 100.0 * float(success.max(1).mean()), "return": float(np.asarray(ep["reward"]).sum(1).mean())}
    if gif_envs:
        out["gif"] = ep["gif"]
    return out


# ---------------------------------------------------------------------------------- a run


@dataclasses.dataclass(frozen=True)
class RunParts:
    """What one (task, seed) run is made of, each part built once at the run's entry from its own
    section of the config (:func:`run_parts`) and handed down to its rounds and evaluations."""

    mesh: Mesh  # devices: envs, episodes and update batches split over it, the agent replicated
    env: Any  # physics: the task's batched env
    told: tdmpc.TOLD  # tdmpc, at the env's obs_dim and action_dim
    gif_config: Any  # gif_size: ports.render.RenderConfig of the evaluation GIFs (None: the env's own view)
    source: RewardSource | None = None  # reward: the TADPoLe model and frame encoder (None: ground truth)
    frame_fn: Callable | None = None  # reward.frames: state (N, ...) -> latents (N, h, w, 4) of the scored frames
    tadpole: TadpoleConfig | None = None  # reward.tadpole, its noise level resolved for the task and mode


def _frame_fn(env, source: RewardSource, cfg: SuperviseConfig) -> Callable:
    """``state (N, ...) -> latents (N, h, w, 4)``: ``env``'s frames of ``cfg.reward.frames`` encoded by ``source``."""
    render_cfg = frame_render_config(cfg.reward.frames, env)
    return lambda state: source.encode(env.render(state, render_cfg))


def run_parts(cfg: SuperviseConfig, task: str, mesh: Mesh, source: RewardSource | None = None) -> RunParts:
    """The parts of a run on ``task`` over ``mesh`` (``cfg.mesh()``) with the reward ``source``
    (built for that mesh; None: the env's ground-truth reward)."""
    from ports.render import RenderConfig

    env = make_task_env(task, cfg.physics)
    told = tdmpc.TOLD(cfg.tdmpc, env.obs_dim, env.action_dim)
    gif_config = RenderConfig(height=cfg.gif_size, width=cfg.gif_size) if parse_task(task).suite == "metaworld" else None
    if source is None:
        return RunParts(mesh, env, told, gif_config)
    return RunParts(mesh, env, told, gif_config, source, _frame_fn(env, source, cfg),
                    resolve_noise_level(cfg.reward.tadpole, task, cfg.reward.composition.mode))


@dataclasses.dataclass
class RunResult:
    run_dir: pathlib.Path
    agent: tdmpc.AgentState
    replay: tdmpc.Replay
    evals: list[dict]
    start_round: int


# the fields that change what round r computes (the resume rule of a2a_jax.checkpoints)
RESUME_MUST_MATCH = ("tdmpc", "reward", "physics", "n_envs", "episode_length", "action_repeat", "max_buffer_size", "train_steps")


def fresh_run(cfg: SuperviseConfig, parts: RunParts, seed: int) -> tuple[jax.Array, dict]:
    """The run's key (of its rounds) and its fresh state ``{"agent", "replay", "progress"}``
    (replicated on ``parts.mesh``)."""
    k_init, key = jax.random.split(jax.random.key(seed))
    told = parts.told
    learner = {"agent": tdmpc.init_agent(told, k_init),
               "replay": tdmpc.init_replay(cfg.buffer_capacity, told.obs_dim, told.action_dim)}
    progress = {"round": jnp.zeros((), jnp.int32), "updates": jnp.zeros((), jnp.int32)}
    return key, {**replicate(learner, parts.mesh), "progress": progress}


def round_keys(key: jax.Array, r: int) -> jax.Array:
    """Round ``r``'s keys: episodes, rewards, updates, evaluation."""
    return jax.random.split(jax.random.fold_in(key, r), 4)


def sampleable_rows(cfg: SuperviseConfig, collected: int) -> int:
    """Replay rows that can start a ``tdmpc.horizon``-step sub-trajectory after ``collected`` agent
    steps (each episode's last ``horizon`` rows cannot)."""
    return collected - (collected // cfg.episode_length) * cfg.tdmpc.horizon


def train_round(cfg: SuperviseConfig, parts: RunParts, key: jax.Array, agent, replay, updates: int, r: int):
    """Round ``r`` of the run of ``key``: episodes, their rewards into the replay buffer, then
    TD-MPC updates up to the collected agent steps. Returns ``(agent, replay, updates, row)``
    (``row``: the round's metrics, TD-MPC's among them once it updates, from agent step
    ``tdmpc.seed_steps`` on)."""
    per_round = cfg.steps_per_round
    step = r * per_round
    k_ep, k_reward, k_update, _ = round_keys(key, r)
    ep = run_episodes(parts.env, parts.told, agent.params, k_ep, n_envs=cfg.n_envs, length=cfg.episode_length,
                      repeat=cfg.action_repeat, step=step, eval_mode=False,
                      random_actions=step < cfg.tdmpc.seed_steps, frame_fn=parts.frame_fn, mesh=parts.mesh)
    if parts.source is None:
        reward = ep["reward"]
    else:
        reward = episode_rewards(parts.source.model, parts.tadpole, ep["latents"], ep["success"], k_reward, parts.mesh)
    tdmpc.check_capacity(replay, per_round)
    replay = tdmpc.add_episodes(replay, ep["obs"], ep["action"], reward, horizon=cfg.tdmpc.horizon)
    replay = replicate(replay, parts.mesh)  # the new rows came split over the mesh
    collected = step + per_round
    metrics: dict[str, Any] = {}
    if collected >= cfg.tdmpc.seed_steps:
        sampleable = sampleable_rows(cfg, collected)
        if sampleable < cfg.tdmpc.batch_size:
            raise ConfigError(f"only {sampleable} replay rows can start a {cfg.tdmpc.horizon}-step sub-trajectory "
                             f"at agent step {collected}, fewer than batch_size {cfg.tdmpc.batch_size}: raise "
                             "tdmpc.seed_steps or lower tdmpc.batch_size")
        while updates < collected:
            agent, replay, metrics = tdmpc.update(parts.told, agent, replay, jax.random.fold_in(k_update, updates),
                                                  num_updates=per_round, mesh=parts.mesh)
            updates += per_round
    row = {"step": collected, "round": r, "episode_reward": float(jnp.mean(reward.sum(1))),
           "episode_gt_reward": float(jnp.mean(ep["reward"].sum(1))),
           "success": 100.0 * float(jnp.mean(ep["success"][:, -1])), **{k: float(v) for k, v in metrics.items()}}
    return agent, replay, updates, row


def _write_gif(path: pathlib.Path, gif: np.ndarray) -> None:
    from a2a_jax.video import write_video

    write_video(str(path), np.concatenate(list(gif.transpose(1, 0, 2, 3, 4)), 2), 20)


def train_run(cfg: SuperviseConfig, task: str, seed: int, run_dir: pathlib.Path, parts: RunParts | None = None,
              on_round: Callable[[int], None] | None = None) -> RunResult:
    """Trains (or resumes) one seed on one task from its ``parts`` (default: built here, the
    ground-truth reward), holding ``run_dir``'s lock; see the module docstring."""
    parts = run_parts(cfg, task, cfg.mesh()) if parts is None else parts
    if cfg.reward.source == "tadpole" and parts.source is None:
        raise ValueError("reward source 'tadpole' needs a RewardSource (model + frame encoder) in its RunParts")
    with output_lock(run_dir):
        return _train_run(cfg, task, seed, run_dir, parts, on_round)


def _train_run(cfg, task, seed, run_dir, parts: RunParts, on_round) -> RunResult:
    key, state = fresh_run(cfg, parts, seed)
    store = Checkpoints(run_dir, cfg.keep_checkpoints)
    latest = resume(store, cfg, must_match=RESUME_MUST_MATCH, tag="supervise")
    if latest is not None:
        state = store.restore(latest, state)
    metrics_path, eval_path = run_dir / "metrics.jsonl", run_dir / "eval.jsonl"
    jsonl_keep(metrics_path, latest)
    evals = jsonl_keep(eval_path, latest)
    start = int(state["progress"]["round"])
    per_round = cfg.steps_per_round
    backend = "mjx" if parse_task(task).suite == "pointmass" else cfg.physics.backend
    print(f"[supervise] {task} seed {seed}: {cfg.reward.method}, {cfg.rounds} rounds x {cfg.n_envs} envs x "
          f"{cfg.episode_length} steps, physics {backend}, buffer {cfg.buffer_capacity}, out {run_dir}", flush=True)
    progress = Progress("supervise", cfg.rounds, unit="rounds", start=start, what=f"{task} seed {seed}: compiling")
    t_last = [time.perf_counter()]

    def step_fn(run, rounds_done: int):  # run: (agent, replay, updates); rounds_done = r + 1 after round r
        agent, replay, updates, row = train_round(cfg, parts, key, *run, rounds_done - 1)
        return (agent, replay, updates), row

    def log(rounds_done: int, row: dict) -> None:
        now = time.perf_counter()
        row["steps_per_s"], t_last[0] = per_round / (now - t_last[0]), now
        jsonl_append(metrics_path, row)
        progress.update(rounds_done, force=True, what=f"{task} seed {seed} training", step=row["step"],
                        reward=row["episode_reward"], gt=row["episode_gt_reward"])

    def report(rounds_done: int, run) -> None:  # evaluations, before the round's checkpoint
        collected, last = rounds_done * per_round, rounds_done == cfg.rounds
        if last or collected // cfg.eval_every > (collected - per_round) // cfg.eval_every:
            k_eval = round_keys(key, rounds_done - 1)[3]
            ev = evaluate(cfg, parts, run[0].params, k_eval, collected, gif_envs=cfg.gif_episodes if last else 0)
            gif = ev.pop("gif", None)
            if gif is not None:
                _write_gif(run_dir / f"rollout_{collected}.gif", gif)
            evals.append(ev)
            jsonl_append(eval_path, ev)
            print(f"[supervise] {task} seed {seed} step {collected}: eval success {ev['success_rate']:.1f}% "
                  f"return {ev['return']:.2f}", flush=True)

    def save(rounds_done: int, run) -> None:
        agent, replay, updates = run
        done = {"round": jnp.asarray(rounds_done, jnp.int32), "updates": jnp.asarray(updates, jnp.int32)}
        store.save(rounds_done * per_round, {"agent": agent, "replay": replay, "progress": done})

    hooks = Hooks(log=log, save=save, ckpt_every=cfg.ckpt_every, report=report,
                  after=None if on_round is None else lambda rounds_done: on_round(rounds_done - 1),
                  checked=lambda row: row if row["step"] >= cfg.tdmpc.seed_steps else {},  # once TD-MPC updates
                  what="training metrics", close=(progress.close,))
    run = (state["agent"], state["replay"], int(state["progress"]["updates"]))
    agent, replay, _ = train_loop(run, range(start + 1, cfg.rounds + 1), step_fn, hooks, store)
    if evals:
        atomic_write_text(run_dir / "result.json",
                          json.dumps({"task": task, "seed": seed, "method": cfg.reward.method, **evals[-1]}))
    return RunResult(run_dir, agent, replay, evals, start)


_SOURCE = CellCache()  # this process's RewardSource of one (reward config, task): loaded once for the task's seeds


def supervise_cell(cfg: SuperviseConfig, task: str, seed: int, log: Callable[[str], None]) -> dict:
    """One (task, seed) run, wherever it runs, its parts built here once (the mesh, then the
    reward source on it, then :func:`run_parts`): its final evaluation row."""
    mesh = cfg.mesh()
    source = None
    if cfg.reward.source != "ground_truth":
        source = _SOURCE.get((cfg.reward, task), lambda: reward_source_from_config(cfg.reward, task, mesh))
    method = cfg.reward.method
    res = train_run(cfg, task, seed, pathlib.Path(cfg.out_dir) / task / method / f"seed_{seed}",
                    run_parts(cfg, task, mesh, source))
    return {"task": task, "seed": seed, "method": method, **res.evals[-1]}


def supervise(cfg: SuperviseConfig) -> list[dict]:
    """Every task x seed as a grid of (task, seed) cells over ``cfg.ray`` (:mod:`a2a_jax.grid`; a
    task's seeds on one worker where possible, its reward models loaded once); returns the final
    evaluations, one row per run, tasks then seeds."""
    cells = [Cell((task, seed), supervise_cell, (cfg, task, seed), group=task) for task in cfg.tasks for seed in cfg.seeds]
    rows: dict[tuple, dict] = {}

    def on_done(cell: Cell, row: dict) -> dict:
        rows[cell.key] = row
        return {k: row[k] for k in ("success_rate", "return") if k in row}

    try:
        run_grid(cells, cfg.ray, on_done, tag="supervise")
    finally:
        _SOURCE.clear()
    return [rows[c.key] for c in cells]
