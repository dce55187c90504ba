"""``a2a demo``: roll the JAX scripted expert of a MetaWorld task in MJX, render it, save a
GIF/MP4 and print whether (and when) each rollout succeeded. ``task=dmc-...`` rolls a DMC
humanoid/dog task under random or zero actions instead and prints its dm_control return."""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np

from a2a_jax.config import setting
from a2a_jax.envs.metaworld.env import MetaWorldConfig, PhysicsConfig, make_env
from a2a_jax.envs.metaworld.rollout import expert_policy, first_success, rollout
from a2a_jax.envs.names import parse_task
from a2a_jax.envs.registry import env_tasks
from a2a_jax.video import write_video
from ports.render import RenderConfig


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    task: str = setting("drawer-open", choices=env_tasks)  # a MetaWorld task or dmc-* (a2a tasks lists them)
    n_envs: int = setting(1, min=1)  # rollouts, rendered side by side
    steps: int = setting(120, min=1)  # env steps per rollout (metaworld allows 500)
    seed: int = 0  # seeds the resets (and DMC's random actions)
    out: str = setting("outputs/demo.gif", suffix=(".gif", ".mp4"))  # the video written
    fps: int = setting(20, min=1)  # frames per second of the video
    render: RenderConfig = RenderConfig()
    physics: PhysicsConfig = PhysicsConfig()
    dmc_policy: str = setting("random", choices=("random", "zero"))  # dmc-* tasks: random or zero actions
    # dmc-* tasks: their view (camera "": the TADPoLe tracking camera)
    dmc_render: RenderConfig = RenderConfig(480, 480, camera="", camera_pos=None, flip_vertical=False)


def render_trace(env, state0, trace, config: RenderConfig) -> np.ndarray:
    """Frames (T+1, B, H, W, 3) of a rollout: the reset state, then every step."""
    qpos = np.concatenate([np.asarray(state0.data.qpos)[None], np.asarray(trace["qpos"])])
    mocap = np.concatenate([np.asarray(state0.data.mocap_pos)[None], np.asarray(trace["mocap_pos"])])
    quat = np.asarray(state0.data.mocap_quat)
    renderer = env._renderer(config)
    return np.stack([renderer.render(q, m, quat, state0.edits.body_pos, state0.edits.site_pos)
                     for q, m in zip(qpos, mocap)])


def run_dmc_demo(cfg: DemoConfig) -> np.ndarray:
    """Returns the (B,) undiscounted returns of the rollouts."""
    from a2a_jax.envs.dmc.env import RENDER_CAMERA, random_policy, rollout, zero_policy
    from a2a_jax.envs.dmc.env import make_env as make_dmc_env

    policies = {"random": random_policy, "zero": zero_policy}
    if cfg.dmc_policy not in policies:
        raise ValueError(f"dmc_policy must be one of {sorted(policies)}, got {cfg.dmc_policy!r}")
    env = make_dmc_env(cfg.task)
    render = dataclasses.replace(cfg.dmc_render, camera=cfg.dmc_render.camera or RENDER_CAMERA[env.domain])
    key_reset, key_policy = jax.random.split(jax.random.PRNGKey(cfg.seed))
    t0 = time.time()
    print(f"[demo] {cfg.task}: compiling and rolling out {cfg.n_envs} env(s) x {cfg.steps} steps of "
          f"{cfg.dmc_policy} actions (first run compiles MJX: minutes on CPU)", flush=True)
    state0 = env.reset(key_reset, cfg.n_envs)
    _, trace = rollout(env, policies[cfg.dmc_policy], state0, key_policy, cfg.steps)
    print(f"[demo] simulated in {time.time() - t0:.1f}s; rendering", flush=True)
    qpos = np.concatenate([np.asarray(state0.data.qpos)[None], np.asarray(trace["qpos"])])
    frames = np.stack([env.render_qpos(q, render) for q in qpos])  # (T+1, B, H, W, 3)
    write_video(cfg.out, np.concatenate(list(frames.transpose(1, 0, 2, 3, 4)), axis=2), cfg.fps)
    returns = np.asarray(trace["reward"]).sum(0)
    for i, ret in enumerate(returns):
        print(f"[demo] env {i}: return {ret:.2f} over {cfg.steps} steps")
    print(f"[demo] video: {cfg.out}")
    return returns


def run_demo(cfg: DemoConfig) -> np.ndarray:
    if parse_task(cfg.task).suite == "dmc":
        return run_dmc_demo(cfg)
    env = make_env(MetaWorldConfig(task=cfg.task, physics=cfg.physics))
    key = jax.random.PRNGKey(cfg.seed)
    t0 = time.time()
    print(f"[demo] {cfg.task}: compiling and rolling out {cfg.n_envs} env(s) x {cfg.steps} steps "
          "(first run compiles MJX: about a minute or two on CPU)", flush=True)
    state0 = env.reset(key, cfg.n_envs)
    _, trace = rollout(env, expert_policy(cfg.task), state0, cfg.steps)
    first = first_success(trace["success"])
    print(f"[demo] simulated in {time.time() - t0:.1f}s; rendering", flush=True)
    frames = render_trace(env, state0, trace, cfg.render)  # (T+1, B, H, W, 3)
    tiled = np.concatenate(list(frames.transpose(1, 0, 2, 3, 4)), axis=2)  # side by side
    write_video(cfg.out, tiled, cfg.fps)
    for i, step in enumerate(first):
        print(f"[demo] env {i}: " + (f"success at step {step}" if step > 0 else f"no success in {cfg.steps} steps"))
    print(f"[demo] success {int((first > 0).sum())}/{cfg.n_envs}; video: {cfg.out}")
    return first
