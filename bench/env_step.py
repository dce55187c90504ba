"""MetaWorld env throughput: batched env steps of each physics backend (C MuJoCo, MJX; the JAX
expert in the loop, one jitted scan) beside CPU ``metaworld`` in the same run, plus host render
frames/s. Prints a table.

    python bench/env_step.py --physics backend=mujoco backend=mjx --envs 1,16,64   # CPU: both backends
    python bench/env_step.py --physics backend=mjx --envs 1,64,1024,4096 --steps 100  # GPU (see bench/gpu.sh)
    python bench/env_step.py --physics backend=mjx "backend=mjx solver_iterations=4 ls_iterations=8"  # compare settings
    python bench/env_step.py --breakdown 4096                  # where one physics step's time goes

Each ``--physics`` entry is a space-separated list of ``PhysicsConfig`` overrides ("" = defaults:
C MuJoCo);
the table gives the expert's success rate beside each speed, so a faster setting that breaks the
task shows it.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import jax
import numpy as np
from timing import seconds_per_call

import a2a_jax
from a2a_jax.config import from_dict, merge, parse_overrides, to_dict
from a2a_jax.envs.metaworld.env import MetaWorldConfig, PhysicsConfig, make_env
from a2a_jax.envs.metaworld.rollout import expert_policy, first_success, rollout
from a2a_jax.tables import markdown_table


def physics_variant(overrides: str) -> PhysicsConfig:
    """``"solver_iterations=4 ls_iterations=8"`` -> PhysicsConfig with those fields replaced."""
    return from_dict(PhysicsConfig, merge(to_dict(PhysicsConfig()), parse_overrides(overrides.split())))


def batched_rate(task: str, physics: PhysicsConfig, n_envs: int, steps: int, repeats: int) -> tuple[float, float, float]:
    """(seconds to the end of the first rollout (compile included), env steps/s of the fastest of
    ``repeats`` further rollouts, expert success rate within ``steps``) at ``n_envs``."""
    env = make_env(MetaWorldConfig(task=task, physics=physics))
    t0 = time.perf_counter()
    state = jax.block_until_ready(jax.device_put(env.reset(jax.random.PRNGKey(0), n_envs)))
    _, trace = jax.block_until_ready(rollout(env, expert_policy(task), state, steps))
    compile_s = time.perf_counter() - t0
    seconds = seconds_per_call(lambda: rollout(env, expert_policy(task), state, steps), repeats, best=True,
                               warmup=False)
    return compile_s, n_envs * steps / seconds, float((first_success(trace["success"]) > 0).mean())


def reference_rate(task: str, steps: int, repeats: int) -> float:
    """Env steps/s of metaworld's own env under its own expert, one process: the fastest of
    ``repeats`` episodes' first ``steps`` steps (resets not timed)."""
    from ports.metaworld_ref import make_reference_env, reference_policy

    env, policy = make_reference_env(task), reference_policy(task)
    times = []
    for _ in range(repeats):
        obs, _ = env.reset()
        t0 = time.perf_counter()
        for _ in range(steps):
            obs, *_ = env.step(np.clip(policy.get_action(obs), -1, 1))
        times.append(time.perf_counter() - t0)
    return steps / min(times)


def render_rate(task: str, size: int, fast: bool, frames: int) -> float:
    from ports.render import RenderConfig

    env = make_env(task)
    state = env.reset(jax.random.PRNGKey(0), frames)
    config = RenderConfig(size, size, fast=fast)
    env.render(jax.tree_util.tree_map(lambda x: x[:2], state), config)  # warm up the context
    t0 = time.perf_counter()
    env.render(state, config)
    return frames / (time.perf_counter() - t0)


def step_breakdown(task: str, physics: PhysicsConfig, n_envs: int, repeats: int = 5) -> list[tuple]:
    """Milliseconds of one batched physics step and of its collision, constraint-building and
    solver parts at ``n_envs`` (each jitted alone on the reset state's data)."""
    from mujoco import mjx
    from mujoco.mjx._src import collision_driver, constraint, solver

    env = make_env(MetaWorldConfig(task=task, physics=dataclasses.replace(physics, backend="mjx")))
    data = jax.block_until_ready(env.reset(jax.random.PRNGKey(0), n_envs).data)
    model = env.sim.model
    parts = {"mjx.step (all)": mjx.step, "collision": collision_driver.collision,
             "make_constraint": constraint.make_constraint, "solver.solve": solver.solve}
    times = {}
    for name, part in parts.items():
        fn = jax.jit(jax.vmap(lambda d, part=part: part(model, d)))
        jax.block_until_ready(fn(data))
        t0 = time.perf_counter()
        for _ in range(repeats):
            jax.block_until_ready(fn(data))
        times[name] = (time.perf_counter() - t0) / repeats * 1e3
    total = times["mjx.step (all)"]
    return [(name, str(n_envs), f"{ms:.2f}", f"{ms / total:.0%}") for name, ms in times.items()]


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    parser = argparse.ArgumentParser()
    parser.add_argument("--task", default="drawer-open")
    parser.add_argument("--envs", default="1,64")
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--render-sizes", default="128")
    parser.add_argument("--render-frames", type=int, default=16)
    parser.add_argument("--physics", nargs="*", default=[""], help="PhysicsConfig override sets to compare")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats of each rate: its fastest is reported")
    parser.add_argument("--breakdown", type=int, default=0, help="envs at which to time a step's parts (0: off)")
    args = parser.parse_args()
    device = jax.devices()[0].device_kind
    if args.breakdown:
        for overrides in args.physics:
            rows = [("part of one physics step", "envs", "ms", "share of step")]
            rows += step_breakdown(args.task, physics_variant(overrides), args.breakdown)
            print(f"\n{args.task}, physics: {overrides or 'default'}, device: {device}")
            print(markdown_table(rows))
        return
    rows = [("what", "physics", "envs", "env steps/s", "physics steps/s", "expert success", "compile s")]
    ref = reference_rate(args.task, 200, args.repeats)
    rows.append(("CPU metaworld (1 process)", "-", "1", f"{ref:,.0f}", f"{5 * ref:,.0f}", "-", "-"))
    for overrides in args.physics:
        physics = physics_variant(overrides)
        for n in (int(x) for x in args.envs.split(",")):
            compile_s, rate, success = batched_rate(args.task, physics, n, args.steps, args.repeats)
            host = physics.backend == "mujoco"
            what = f"C MuJoCo, {physics.threads or os.cpu_count()} threads" if host else f"MJX on {device}"
            rows.append((what, overrides or "default", str(n), f"{rate:,.0f}",
                         f"{5 * rate:,.0f}", f"{success:.0%} in {args.steps} steps", f"{compile_s:.0f}"))
            print(rows[-1], flush=True)
    for size in (int(x) for x in args.render_sizes.split(",")):
        for fast in (False, True):
            fps = render_rate(args.task, size, fast, args.render_frames)
            rows.append((f"render {size}px {'fast' if fast else 'default'}", "-", "-", f"{fps:,.1f} frames/s", "", "", ""))
    print(f"\n{args.task}, device: {device}, {os.cpu_count()} CPU cores, load average {os.getloadavg()[0]:.1f}")
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
