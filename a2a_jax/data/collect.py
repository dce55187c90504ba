"""``a2a collect``: demonstration datasets (paper §4.1) from batched envs and batched policies,
rendered on the way, written in the format of :mod:`a2a_jax.data.format`.

A dataset is ``tasks`` × ``policies`` (a policy mix: each :class:`PolicySpec` takes the expert
action with probability ``p_expert`` each step, else a uniform random one; 1.0 = the expert,
0.3 = the paper's suboptimal agent) × ``episodes``, simulated ``batch_size`` envs at a time,
one shard per batch. Episode length: an episode ends ``steps_after_success`` steps after its
first success (so every video shows the finished task for a moment), or at ``max_steps``
(always, when ``steps_after_success`` is null). Shard ``i`` of (task, policy) is drawn from
``fold_in(PRNGKey(seed), crc32(task), crc32(policy), i)``: the same config gives the same
bytes, and a task's shards do not depend on which other tasks the dataset holds.

The expert: MetaWorld's scripted JAX experts, or (``agent=<run dir>``) a TD-MPC agent trained by
``a2a supervise``, loaded by :func:`a2a_jax.rl.agent.agent_expert` and passed in as an
:class:`AgentExpert` (its eval-mode planner, in the env it was trained in, one recorded step =
``action_repeat`` env steps, as it was trained); that is how the DMC demos
(humanoid, dog walking; configs/collect_dmc*.yaml) are made. The manifest records the run dir
and its checkpoint's step (``agent_step``), so a resume after the run trained on is refused.

The source (``source``): ``mjx`` = the batched MJX envs above; ``reference`` = metaworld's own
CPU envs and scripted policies for any of its 50 v3 tasks (``ports.metaworld_corpus``; offline
collection such as the prior's corpus, ``configs/collect_corpus.yaml``), p_expert 1.0 only;
``action_repeat`` k records every k-th env step, each action (the script's at the recorded
frame) held for k env steps.
Tasks outside the paper's prompt table are captioned from ``configs/corpus_captions.yaml``.
With ``views`` (source=reference only) each episode has its own camera, look and action noise
(``ports/corpus_views.py``; the web-like corpus, ``configs/collect_corpus_web.yaml``), recorded
per frame in the shard.

Resume: rerunning the same config skips shards the manifest lists (checksum verified) and
collects the rest; a shard whose checksum fails stops the run with an error naming it.

:func:`run_episodes` is environment-agnostic: any env with ``reset(key, n) -> state``,
``step(state, action) -> state`` (``state.reward``, ``state.success``, ``state.obs`` batched)
and ``render(state, RenderConfig) -> uint8 (B, H, W, 3)``, and any batched policy
``policy(state, key) -> action (B, A)`` (the key is fresh each step; deterministic policies
ignore it), or, given a start ``carry``, a policy with memory ``policy(state, key, carry) ->
(action, carry)`` (the planner's warm start). Only :func:`metaworld_policy` and
:func:`episode_source` know which envs and experts exist.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import pathlib
import re
import time
import zlib
from typing import Any, Callable

import jax
import numpy as np

from a2a_jax.config import ConfigError, setting, to_dict
from a2a_jax.data.format import (
    FORMAT,
    MANIFEST,
    VERSION,
    DatasetError,
    check_shard,
    mjx_state,
    read_manifest,
    sha256_file,
    shard_file,
    write_manifest,
    write_npz,
)
from a2a_jax.envs.metaworld.env import MetaWorldConfig, PhysicsConfig, make_env
from a2a_jax.envs.metaworld.experts import noisy_expert
from a2a_jax.envs.metaworld.rollout import first_success
from a2a_jax.envs.names import parse_task
from a2a_jax.envs.registry import env_tasks
from a2a_jax.grid import Cell, GridConfig, run_grid
from a2a_jax.prompts import corpus_captions, corpus_prompts, seen_tasks
from a2a_jax.run_folder import LOCK_FILE, TMP_SUFFIX, output_lock, remove_temp_files
from ports.corpus_views import ViewsConfig, episode_view, validate_views
from ports.render import RenderConfig

SOURCES = ("mjx", "reference")


def collect_tasks() -> list[str]:
    """Every task ``a2a collect`` can record: our envs' tasks and, with ``source=reference``, the
    corpus's 50 MetaWorld tasks."""
    return env_tasks() + [t for t in corpus_captions() if t not in env_tasks()]

@dataclasses.dataclass(frozen=True)
class PolicySpec:
    name: str = "expert"  # shard names: shards/<task>/<name>-<index>.npz
    p_expert: float = setting(1.0, min=0, max=1)  # probability of the expert's action each step, else U[-1, 1]^A
    episodes: int = setting(25, min=1)  # per task


@dataclasses.dataclass(frozen=True)
class CollectConfig:
    out: str = "outputs/demos/expert"  # dataset folder written (resumed when it exists)
    tasks: tuple[str, ...] = setting(seen_tasks(), choices=collect_tasks)  # tasks collected, one shard set each
    policies: tuple[PolicySpec, ...] = (PolicySpec(),)  # policy mixes: {name, p_expert, episodes} each
    batch_size: int = setting(25, min=1)  # envs simulated together = episodes per shard
    max_steps: int = setting(200, min=1)  # longest episode (env steps)
    steps_after_success: int | None = setting(10, min=0)  # None: every episode runs max_steps
    seed: int = 0  # seeds resets and the suboptimal actions
    compress: bool = True  # deflate shards (level 1, deterministic); false stores raw arrays
    render: RenderConfig = RenderConfig()
    physics: PhysicsConfig = PhysicsConfig()  # MetaWorld's scripted experts (an agent runs in its training env)
    # the expert: "" = MetaWorld's scripted experts; an `a2a supervise` run dir
    # (<out_dir>/<task>/<method>/seed_<k>) = its TD-MPC agent, on its one task
    agent: str = ""
    agent_step: int | None = None  # the agent's checkpoint (agent step); null = the newest
    action_repeat: int = setting(1, min=1)  # env steps per recorded step (an agent's: as in its run)
    # scripted experts' envs: "mjx" (our batched envs, any physics.backend) | "reference" (metaworld's own on CPU)
    source: str = setting("mjx", choices=SOURCES)
    # source=reference: each episode's camera, look and action noise (ports.corpus_views; off while views.looks is empty)
    views: ViewsConfig = ViewsConfig()
    # the shards over Ray workers (a2a_jax.grid, docs/cluster.md), e.g. ray.workers=2; each worker writes its shards,
    # this process the manifest; default: one after another in this process. Not part of the dataset's identity
    ray: GridConfig = GridConfig(workers=1)


@dataclasses.dataclass(frozen=True)
class ShardPlan:
    task: str
    policy: PolicySpec
    index: int
    episodes: int

    @property
    def file(self) -> str:
        return shard_file(self.task, self.policy.name, self.index)


@dataclasses.dataclass(frozen=True)
class ShardReport:
    file: str
    episodes: int
    frames: int  # valid frames written
    successes: int
    seconds: float  # 0 when skipped
    skipped: bool


# ------------------------------------------------------------------------------------ config


def validate(cfg: CollectConfig) -> None:
    """Raises ConfigError naming the first bad value of ``cfg``."""
    from a2a_jax.envs.metaworld.tasks import task_names
    from a2a_jax.prompts import corpus_captions

    if cfg.source not in SOURCES:
        raise ConfigError(f"source must be one of {SOURCES}, got {cfg.source!r}")
    if cfg.source == "reference":
        noisy = [p.name for p in cfg.policies if p.p_expert != 1.0]
        if cfg.agent or noisy or cfg.physics != PhysicsConfig():
            raise ConfigError("source=reference rolls metaworld's scripted policies on CPU MuJoCo: no agent, no "
                              f"physics settings, p_expert 1.0 only (policies {noisy} are not)")
    if cfg.views.enabled:
        if cfg.source != "reference":
            raise ConfigError("views (per-episode cameras and looks) need source=reference")
        if (cfg.render.camera, cfg.render.camera_pos, cfg.render.web_look) != ("", None, False):
            raise ConfigError("views replace render.camera, render.camera_pos and render.web_look; set "
                              "render.camera='' render.camera_pos=null render.web_look=false")
        validate_views(cfg.views)
    if not cfg.tasks or len(set(cfg.tasks)) != len(cfg.tasks):
        raise ConfigError(f"tasks must be a non-empty list without repeats, got {list(cfg.tasks)}")
    if cfg.agent:
        if len(cfg.tasks) != 1:
            raise ConfigError(f"an agent ({cfg.agent!r}) acts on the one task it was trained on; "
                              f"got tasks {list(cfg.tasks)}")
        if cfg.physics != PhysicsConfig():
            raise ConfigError("physics configures MetaWorld's scripted experts; an agent runs in the env it was "
                              "trained in (its a2a supervise run's physics.backend)")
        noisy = [p.name for p in cfg.policies if p.p_expert != 1.0]
        if noisy:
            raise ConfigError(f"policies {noisy}: an agent's demos take its every action (p_expert 1.0)")
    else:
        known = tuple(corpus_captions()) if cfg.source == "reference" else task_names()
        unknown = [t for t in cfg.tasks if t not in known]
        if unknown:
            raise ConfigError(f"unknown task(s) {unknown} for the scripted experts; valid tasks: {task_names()} "
                              "(other tasks need agent=<a2a supervise run dir>)")
        if (cfg.action_repeat != 1 and cfg.source != "reference") or cfg.agent_step is not None:
            raise ConfigError("action_repeat and agent_step apply to an agent (agent=<run dir>) or, action_repeat, "
                              "to source=reference; the MJX scripted experts act every env step")
    unprompted = [t for t in cfg.tasks if corpus_prompts(parse_task(t).task) is None]
    if unprompted:
        raise ConfigError(f"task(s) {unprompted} have no prompts (configs/prompts.yaml, configs/corpus_captions.yaml); "
                          "a dataset needs them")
    names = [p.name for p in cfg.policies]
    if not names or len(set(names)) != len(names):
        raise ConfigError(f"policies must be non-empty with distinct names, got {names}")
    for p in cfg.policies:
        if not re.fullmatch(r"[a-z0-9_]+", p.name):
            raise ConfigError(f"policy name {p.name!r} must match [a-z0-9_]+ (it names shard files)")
        if not 0.0 <= p.p_expert <= 1.0:
            raise ConfigError(f"policy {p.name!r}: p_expert must be in [0, 1], got {p.p_expert}")
        if p.episodes < 1:
            raise ConfigError(f"policy {p.name!r}: episodes must be >= 1, got {p.episodes}")
    for key in ("batch_size", "max_steps", "action_repeat"):
        if getattr(cfg, key) < 1:
            raise ConfigError(f"{key} must be >= 1, got {getattr(cfg, key)}")
    if cfg.steps_after_success is not None and cfg.steps_after_success < 0:
        raise ConfigError(f"steps_after_success must be >= 0 or null, got {cfg.steps_after_success}")


def plan_shards(cfg: CollectConfig) -> list[ShardPlan]:
    """Every shard of the dataset, in manifest order: task, policy, index."""
    return [ShardPlan(task, spec, i, min(cfg.batch_size, spec.episodes - start))
            for task in cfg.tasks for spec in cfg.policies
            for i, start in enumerate(range(0, spec.episodes, cfg.batch_size))]


def shard_key(seed: int, task: str, policy: str, index: int) -> jax.Array:
    key = jax.random.PRNGKey(seed)
    for name in (task, policy):
        key = jax.random.fold_in(key, zlib.crc32(name.encode()) & 0x7FFFFFFF)
    return jax.random.fold_in(key, index)


def recorded_config(cfg: CollectConfig) -> dict:
    """The config as the manifest stores it (JSON types, without the output path), with the keys
    of its expert only: ``physics`` for the scripted experts; ``agent``, ``agent_step`` and
    ``action_repeat`` for an agent."""
    values = to_dict(cfg)
    del values["out"], values["ray"]  # where it is written and runs, not what
    drop = {"agent": ("physics",), "reference": ("physics", "agent", "agent_step"), "mjx": ("agent", "agent_step", "action_repeat")}
    for key in drop["agent" if cfg.agent else cfg.source]:
        del values[key]
    if not cfg.views.enabled:  # datasets collected before views existed keep their config
        del values["views"]
    return json.loads(json.dumps(values))


# ---------------------------------------------------------------------------- episodes (generic)


def episode_end(first: np.ndarray, max_steps: int, steps_after_success: int | None) -> np.ndarray:
    """(B,) env steps of each episode from its 1-based first-success step (-1: none yet)."""
    if steps_after_success is None:
        return np.full(first.shape, max_steps)
    return np.where(first > 0, np.minimum(first + steps_after_success, max_steps), max_steps)




_jit = functools.cache(jax.jit)  # one compiled function per (hashable) policy


def _render_active(env, host_state, active: np.ndarray, config: RenderConfig) -> np.ndarray:
    """uint8 (B, H, W, 3): frames of the envs where ``active`` (B,), zeros elsewhere, from a
    state held in host (numpy) arrays (slicing device arrays would compile a gather per shape)."""
    if active.all():
        return env.render(host_state, config)
    out = np.zeros((active.size, config.height, config.width, 3), np.uint8)
    idx = np.flatnonzero(active)
    if idx.size:
        out[idx] = env.render(jax.tree_util.tree_map(lambda x: x[idx], host_state), config)
    return out


def run_episodes(env, policy: Callable, key: jax.Array, n_envs: int, *, max_steps: int,
                 steps_after_success: int | None, render: RenderConfig, episodes: int | None = None,
                 record: Callable = mjx_state, carry: Any = None, jit_policy: bool = True) -> dict[str, np.ndarray]:
    """Runs ``n_envs`` episodes together (see the module doc for ``env`` and ``policy``; with a
    ``carry``, the policy takes and returns it) and returns the shard arrays of
    :mod:`a2a_jax.data.format` for the first ``episodes`` of them (default all; the others only
    keep the batch shape, and so the compiled step, fixed); ``jit_policy=False`` for a host
    (numpy) policy. ``record(state)`` gives the per-frame
    state arrays. Each step is dispatched before the previous frame is rendered, so simulation
    and rendering overlap; stepping stops once every kept episode has ended."""
    episodes = n_envs if episodes is None else episodes
    k_reset, k_act = jax.random.split(key)
    act = _jit(policy) if jit_policy else policy
    state = env.reset(k_reset, n_envs)
    frames = np.zeros((episodes, max_steps + 1, render.height, render.width, 3), np.uint8)
    first = np.full(n_envs, -1)
    kept = np.arange(n_envs) < episodes
    end = np.where(kept, episode_end(first, max_steps, steps_after_success), -1)
    states, actions, rewards, success = [], [], [], []
    t = 0
    while True:
        stepping = t < end.max()
        if stepping:
            if carry is None:
                action = act(state, jax.random.fold_in(k_act, t))
            else:
                action, carry = act(state, jax.random.fold_in(k_act, t), carry)
            nxt = env.step(state, action)
        host = jax.device_get(state)  # one transfer; recording and rendering read it
        states.append(record(host))
        frames[:, t] = _render_active(env, host, t <= end, render)[:episodes]
        if not stepping:
            break
        actions.append(np.asarray(action))
        rewards.append(np.asarray(nxt.reward, np.float32))
        success.append(np.asarray(nxt.success, bool))
        first = np.where(success[-1] & (first < 0), t + 1, first)
        end = np.where(kept, episode_end(first, max_steps, steps_after_success), -1)
        state, t = nxt, t + 1
    end = end[:episodes]
    step_mask = np.arange(t)[None] < end[:, None]  # (E, T)
    frame_mask = np.arange(t + 1)[None] <= end[:, None]  # (E, T+1)

    def stack(xs, mask):
        x = np.stack([v[:episodes] for v in xs], 1)
        return np.where(mask.reshape(mask.shape + (1,) * (x.ndim - 2)), x, np.zeros((), x.dtype))

    out = {k: stack([s[k] for s in states], frame_mask) for k in states[0]}
    out.update(frames=frames[:, : t + 1], length=end.astype(np.int32),
               actions=stack(actions, step_mask).astype(np.float32),
               rewards=stack(rewards, step_mask), success=stack(success, step_mask))
    return out


# ------------------------------------------------------------------------------ envs and experts


@functools.cache
def metaworld_policy(task: str, p_expert: float) -> Callable:
    """``policy(state, key) -> (B, 4)``: the JAX expert (shown the true goal) with probability
    ``p_expert`` per env and step, else uniform random."""

    def policy(state, key):
        return noisy_expert(task, key, state.obs, p_expert, goal=state.task_vars["target_pos"])

    return policy


@dataclasses.dataclass(frozen=True)
class EpisodeSource:
    """What rolls a shard's episodes: the env, the policy, its start carry (None: none), and whether
    the policy is JAX (jitted) or a host function."""

    env: Any
    policy: Callable
    carry: Any = None
    jit: bool = True
    record: Callable = mjx_state  # the per-frame state arrays a shard keeps


@dataclasses.dataclass(frozen=True)
class AgentExpert:
    """A trained agent as the expert of an ``agent=`` dataset (built above this layer:
    :func:`a2a_jax.rl.agent.agent_expert`): its task, checkpoint step and episode source."""

    task: str
    step: int  # the checkpoint's agent step, recorded in the manifest
    source: EpisodeSource
    physics: Any  # the env physics the agent was trained on (its BackendConfig)


def episode_source(cfg: CollectConfig, task: str, spec: PolicySpec, agent: AgentExpert | None = None,
                   first_episode: int = 0) -> EpisodeSource:
    """The env and policy of ``task``'s shards: the agent's, or MetaWorld's scripted expert mix;
    with ``views``, env ``j`` shows the view of episode ``first_episode + j``. Refuses episodes
    longer than the env allows."""
    if agent is not None:
        source = agent.source
    elif cfg.source == "reference":
        from ports.metaworld_corpus import reference_envs, view_record

        env = reference_envs(task, cfg.action_repeat)
        if cfg.views.enabled:
            env.set_views([episode_view(cfg.views, task, first_episode + j, cfg.seed) for j in range(cfg.batch_size)])
            source = EpisodeSource(env, env.policy, jit=False, record=view_record)
        else:
            env.set_views(None)
            source = EpisodeSource(env, env.policy, jit=False)
    else:
        source = EpisodeSource(make_env(MetaWorldConfig(task=task, physics=cfg.physics)),
                               metaworld_policy(task, spec.p_expert))
    limit = source.env.max_path_length
    if cfg.max_steps * cfg.action_repeat > limit:
        raise ConfigError(f"max_steps {cfg.max_steps} x action_repeat {cfg.action_repeat} exceeds {task}'s "
                          f"episode limit of {limit} env steps")
    return source


# ------------------------------------------------------------------------------------- dataset


def shard_entry(plan: ShardPlan, arrays: dict[str, np.ndarray], path: pathlib.Path) -> dict:
    return {"file": plan.file, "task": plan.task, "policy": plan.policy.name, "index": plan.index,
            "episodes": plan.episodes, "steps": int(arrays["actions"].shape[1]),
            "lengths": arrays["length"].tolist(), "first_success": first_success(arrays["success"].T).tolist(),
            "bytes": path.stat().st_size, "sha256": sha256_file(path)}


def counts(entries: list[dict]) -> dict:
    """Episodes, successes and valid frames per task and in total."""
    def tally(es):
        return {"episodes": sum(e["episodes"] for e in es),
                "successes": sum(sum(f > 0 for f in e["first_success"]) for e in es),
                "frames": sum(sum(n + 1 for n in e["lengths"]) for e in es)}

    tasks = sorted({e["task"] for e in entries})
    return {"total": tally(entries), "tasks": {t: tally([e for e in entries if e["task"] == t]) for t in tasks}}


def build_manifest(cfg: CollectConfig, plans: list[ShardPlan], done: dict[str, dict]) -> dict:
    entries = [done[p.file] for p in plans if p.file in done]
    prompts = {t: dataclasses.asdict(corpus_prompts(parse_task(t).task)) for t in cfg.tasks}
    return {"format": FORMAT, "version": VERSION, "config": recorded_config(cfg), "prompts": prompts,
            "counts": counts(entries), "complete": len(entries) == len(plans),
            "expected_shards": len(plans), "shards": entries}


def finished_shards(root: pathlib.Path, cfg: CollectConfig) -> dict[str, dict]:
    """Manifest entries of the shards already collected at ``root`` (none if it holds no dataset);
    refuses a dataset of another config and a shard that fails its checksum."""
    if not (root / "manifest.json").exists():
        return {}
    manifest = read_manifest(root)
    want = recorded_config(cfg)
    if manifest["config"] != want:
        diff = sorted(k for k in want if manifest["config"].get(k) != want[k])
        hint = (f"; its agent checkpoint was step {manifest['config'].get('agent_step')}: pass that agent_step= to "
                "finish it" if diff == ["agent_step"] else "")
        raise DatasetError(f"{str(root)!r} holds a dataset collected with another config (differs in {diff}); "
                           f"choose another out= or delete it{hint}")
    done = {}
    for entry in manifest["shards"]:
        if (root / entry["file"]).is_file():  # a missing one is recollected
            check_shard(root, entry)
            done[entry["file"]] = entry
    return done


def refuse_foreign_folder(root: pathlib.Path) -> None:
    """Refuses to collect into a folder holding anything but a dataset (a training run, say)."""
    ours = {LOCK_FILE, MANIFEST, "shards"}
    foreign = sorted(p.name for p in root.iterdir() if p.name not in ours and not p.name.endswith(TMP_SUFFIX))
    if foreign:
        raise DatasetError(f"{str(root)!r} is not empty and holds no a2a dataset (it has {foreign[:3]}"
                           f"{'...' if len(foreign) > 3 else ''}); choose another out= or an empty folder")


def collect(cfg: CollectConfig, log: Callable[[str], None] = print,
            agent: AgentExpert | None = None) -> list[ShardReport]:
    """Collects (or resumes) the dataset ``cfg`` describes under ``cfg.out``, holding its lock;
    ``cfg.agent`` needs its ``agent`` (:func:`a2a_jax.rl.agent.collect_demos` loads it)."""
    validate(cfg)
    if bool(cfg.agent) != (agent is not None):
        raise ConfigError(f"agent={cfg.agent!r} and the expert agent given ({agent is not None}) disagree: "
                          "collect an agent's demos with a2a collect (a2a_jax.rl.agent.collect_demos)")
    root = pathlib.Path(cfg.out)
    if root.is_dir():
        refuse_foreign_folder(root)
    with output_lock(root, "out"):
        return _collect(cfg, root, log, agent)


def _collect(cfg: CollectConfig, root: pathlib.Path, log: Callable[[str], None],
             agent: AgentExpert | None) -> list[ShardReport]:
    if agent is not None:
        cfg = dataclasses.replace(cfg, agent_step=agent.step)  # recorded: a resume must use this checkpoint
        log(f"[collect] expert: TD-MPC agent {cfg.agent} ({agent.task}, agent step {agent.step}), eval-mode planning, "
            f"physics {agent.physics.backend}")
    for stale in remove_temp_files(root):
        log(f"[collect] removed unfinished {stale}")
    plans, done = plan_shards(cfg), finished_shards(root, cfg)
    reports = {}
    for plan in plans:
        if plan.file in done:
            e = done[plan.file]
            reports[plan.file] = ShardReport(plan.file, plan.episodes, sum(n + 1 for n in e["lengths"]),
                                             sum(f > 0 for f in e["first_success"]), 0.0, True)
            log(f"[collect] {plan.file}: done before, skipped")
    cells = [Cell((plan.task, plan.policy.name, plan.index), collect_shard, (cfg, root, plan, agent), group=plan.task)
             for plan in plans if plan.file not in done]

    def on_done(cell: Cell, result) -> dict:  # the manifest: written here only
        plan, (entry, seconds) = cell.args[2], result
        done[plan.file] = entry
        write_manifest(root, build_manifest(cfg, plans, done))
        r = reports[plan.file] = ShardReport(plan.file, plan.episodes, sum(n + 1 for n in entry["lengths"]),
                                             sum(f > 0 for f in entry["first_success"]), seconds, False)
        return {"shard": plan.file, "episodes": f"{r.episodes} ({r.successes} successful)", "frames": r.frames,
                "seconds": round(seconds, 1)}

    run_grid(cells, cfg.ray, on_done, tag="collect", log=log, done_before=len(plans) - len(cells))
    write_manifest(root, build_manifest(cfg, plans, done))
    return [reports[p.file] for p in plans]


def collect_shard(cfg: CollectConfig, root: pathlib.Path, plan: ShardPlan, agent: AgentExpert | None,
                  log: Callable[[str], None]) -> tuple[dict, float]:
    """One shard, wherever it runs: its episodes written to ``root / plan.file``; ``(manifest entry, seconds)``."""
    t0 = time.perf_counter()
    source = episode_source(cfg, plan.task, plan.policy, agent, first_episode=plan.index * cfg.batch_size)
    arrays = run_episodes(source.env, source.policy, shard_key(cfg.seed, plan.task, plan.policy.name, plan.index),
                          cfg.batch_size, max_steps=cfg.max_steps, steps_after_success=cfg.steps_after_success,
                          render=cfg.render, episodes=plan.episodes, carry=source.carry, jit_policy=source.jit,
                          record=source.record)
    write_npz(root / plan.file, arrays, cfg.compress)
    return shard_entry(plan, arrays, root / plan.file), time.perf_counter() - t0


def summary(cfg: CollectConfig, reports: list[ShardReport]) -> str:
    """The one line ``a2a collect`` ends with: the dataset's totals and this run's shards."""
    c = read_manifest(cfg.out)["counts"]["total"]
    new = [r for r in reports if not r.skipped]
    return (f"[collect] {cfg.out}: {c['episodes']} episodes ({c['successes']} successful), {c['frames']} frames; "
            f"{len(new)} shard(s) collected now, {len(reports) - len(new)} skipped")
