"""A trained TD-MPC agent, loaded from an ``a2a supervise`` run, as a batched policy (the agent
source of ``a2a collect``: :func:`agent_expert`, :func:`collect_demos`).

A run directory is ``<out_dir>/<task>/<method>/seed_<k>`` (:mod:`a2a_jax.rl.supervise`): the
run's ``config.yaml`` and ``checkpoints/<agent step>``. :func:`load_agent` restores only the
online TOLD parameters of one checkpoint (not the optimizer states or the replay buffer), after
checking the task and every parameter shape against the TOLD that the run's config and the
task's env give.

How the agent acts (:func:`planner_policy`): TD-MPC's latent MPPI planning in eval mode, as the
official evaluation rolls a trained agent (brown-palm/adapt2act ``src/vidtadpole_train.py``
``evaluate``, from nicklashansen/tdmpc: ``agent.plan(obs, eval_mode=True, step=step, t0=t==0)``):
no exploration noise, each plan warm-started from the previous step's shifted mean, the horizon
and std floor of the checkpoint's step. The returns the paper reports are this planner's; the
policy prior π only proposes 5% of the planner's samples and is not what the runs evaluated, so
it is not offered as the demonstrator.
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib
from typing import Callable

import jax
import jax.numpy as jnp

from a2a_jax.checkpoints import CheckpointError, Checkpoints
from a2a_jax.config import ConfigError
from a2a_jax.data.collect import AgentExpert, CollectConfig, EpisodeSource, ShardReport, collect, validate
from a2a_jax.envs.base import BackendConfig
from a2a_jax.envs.registry import make_task_env
from a2a_jax.envs.wrappers import action_repeat
from a2a_jax.errors import MissingFileError
from a2a_jax.rl import tdmpc


@dataclasses.dataclass(frozen=True)
class TrainedAgent:
    run_dir: pathlib.Path
    task: str  # the env task it was trained on
    step: int  # agent step of the checkpoint
    action_repeat: int  # env steps per agent step in training
    physics: BackendConfig  # the physics engine it was trained on
    told: tdmpc.TOLD
    params: dict  # online TOLD parameters {"encoder", "dynamics", "reward", "pi", "q1", "q2"}


def run_task(run_dir: pathlib.Path, tasks: tuple[str, ...]) -> str:
    """The task of a supervise run dir ``<out_dir>/<task>/<method>/seed_<k>`` whose config lists ``tasks``."""
    task = run_dir.parent.parent.name
    if not run_dir.name.startswith("seed_") or task not in tasks:
        raise ConfigError(f"{str(run_dir)!r} is not an a2a supervise run dir <out_dir>/<task>/<method>/seed_<k> "
                         f"of its config's tasks {list(tasks)}")
    return task


def _checkpoints(run_dir: pathlib.Path):
    import orbax.checkpoint as ocp

    return ocp.CheckpointManager((run_dir / "checkpoints").absolute(), item_handlers=ocp.PyTreeCheckpointHandler(),
                                 options=ocp.CheckpointManagerOptions(create=False))


def load_agent(run_dir: str | pathlib.Path, task: str, step: int | None = None) -> TrainedAgent:
    """The agent of the supervise run at ``run_dir``, checked to be ``task``'s, at checkpoint
    ``step`` (default the newest that verifies). FileNotFoundError names a missing run, config or
    checkpoint; CheckpointError one that does not verify; ConfigError (a ValueError) a task or
    parameter shape that does not match."""
    import orbax.checkpoint as ocp

    from a2a_jax.config import load_config
    from a2a_jax.rl.supervise import SuperviseConfig

    run_dir = pathlib.Path(run_dir)
    if not (run_dir / "config.yaml").is_file():
        raise MissingFileError(f"no a2a supervise run at {str(run_dir)!r} (no config.yaml); train one with "
                                f"`a2a supervise reward.source=ground_truth tasks=[{task}]`")
    run = load_config(SuperviseConfig, run_dir / "config.yaml")
    trained_on = run_task(run_dir, run.tasks)
    if trained_on != task:
        raise ConfigError(f"agent {str(run_dir)!r} was trained on {trained_on!r}, not on {task!r}")
    if not (run_dir / "checkpoints").is_dir():
        raise MissingFileError(f"agent {str(run_dir)!r} ({task}) has no checkpoint: {str(run_dir / 'checkpoints')!r} "
                                f"does not exist (a run saves every ckpt_every={run.ckpt_every} rounds and at its end)")
    store = Checkpoints(run_dir)
    steps = store.steps()
    if step is None and steps:
        step = store.last_good()
        if step is None:
            raise CheckpointError(f"agent {str(run_dir)!r} ({task}): none of its checkpoints {steps} verifies "
                                  f"(step {steps[-1]}: {store.problem(steps[-1])})")
    if step not in steps:
        raise MissingFileError(f"agent {str(run_dir)!r} ({task}) has no checkpoint at agent step {step}; it has {steps}")
    why = store.problem(step)
    if why is not None:
        raise CheckpointError(f"agent {str(run_dir)!r} ({task}) checkpoint {step} cannot be used: {why}")
    mgr = _checkpoints(run_dir)
    try:
        env = make_task_env(task, run.physics)
        told = tdmpc.TOLD(run.tdmpc, env.obs_dim, env.action_dim)
        target = jax.eval_shape(told.init, jax.random.key(0))
        saved = mgr.item_metadata(step).tree["agent"]["params"]
        _check_shapes(run_dir, task, step, target, saved)
        item = {"agent": {"params": target}}
        restored = mgr.restore(step, args=ocp.args.PyTreeRestore(
            item=item, restore_args=ocp.checkpoint_utils.construct_restore_args(item), partial_restore=True))
    finally:
        mgr.close()
    return TrainedAgent(run_dir, task, int(step), run.action_repeat, run.physics, told, restored["agent"]["params"])


def _check_shapes(run_dir, task, step, target: dict, saved: dict) -> None:
    want = {jax.tree_util.keystr(k): v.shape for k, v in jax.tree_util.tree_leaves_with_path(target)}
    have = {jax.tree_util.keystr(k): tuple(v.shape) for k, v in jax.tree_util.tree_leaves_with_path(saved)}
    bad = [f"{k}: checkpoint {have.get(k)}, {task} + the run's tdmpc config {want.get(k)}"
           for k in sorted(set(want) | set(have)) if want.get(k) != have.get(k)]
    if bad:
        raise ConfigError(f"agent {str(run_dir)!r} checkpoint {step} does not fit {task}'s TOLD "
                         f"({len(bad)} parameters differ, first: {bad[0]})")


@functools.cache
def planner_policy(told: tdmpc.TOLD, step: int) -> Callable:
    """``policy(state, key, carry) -> (action (B, A), carry)``: one eval-mode plan per env from
    ``state.obs`` (B, D). ``carry = (params, mean (B, H, A), first bool ())``; start it with
    :func:`planner_carry`. Env i plans with ``fold_in(key, i)`` (:func:`tdmpc.plan`)."""
    horizon = tdmpc.planning_horizon(told.cfg, step)

    def policy(state, key, carry):
        params, mean, first = carry
        action, mean = tdmpc.plan(told, params, state.obs, mean, first, step, key, horizon=horizon, eval_mode=True)
        return action, (params, mean, jnp.bool_(False))

    return policy


def planner_carry(agent: TrainedAgent, n_envs: int):
    """The carry of :func:`planner_policy` at an episode start: the agent's params, a zero mean."""
    return agent.params, jnp.zeros((n_envs, agent.told.cfg.horizon, agent.told.action_dim)), jnp.bool_(True)


def agent_expert(cfg: CollectConfig) -> AgentExpert:
    """The TD-MPC agent of ``cfg.agent`` (its checkpoint ``cfg.agent_step``, default the newest) as
    the expert of ``cfg.tasks[0]``, checked against ``cfg``."""
    agent = load_agent(cfg.agent, cfg.tasks[0], cfg.agent_step)
    if agent.action_repeat != cfg.action_repeat:
        raise ConfigError(f"action_repeat {cfg.action_repeat} differs from agent {cfg.agent!r}'s "
                          f"({agent.action_repeat}: it acts every {agent.action_repeat} env steps); set "
                          f"action_repeat={agent.action_repeat}")
    env = action_repeat(make_task_env(cfg.tasks[0], agent.physics), cfg.action_repeat)
    source = EpisodeSource(env, planner_policy(agent.told, agent.step), planner_carry(agent, cfg.batch_size))
    return AgentExpert(agent.task, agent.step, source, agent.physics)


def collect_demos(cfg: CollectConfig, log: Callable[[str], None] = print) -> list[ShardReport]:
    """:func:`a2a_jax.data.collect.collect` of ``cfg``, its expert the agent ``cfg.agent`` names (if any,
    loaded once ``cfg`` is valid)."""
    validate(cfg)
    return collect(cfg, log, agent_expert(cfg) if cfg.agent else None)
