"""DMC env throughput: batched env steps of each physics backend (C MuJoCo on the suite's own
model, MJX on its conversion; random actions inside one jitted scan) at given env counts, beside
dm_control's own env (``suite.load``, one process) and bare C MuJoCo (``mj_step`` in a Python
loop, one thread), all over the same first steps of episodes, in the same run. Prints a
markdown table naming the device.

    python bench/dmc_step.py                                                 # CPU: both backends at 1, 64 envs
    python bench/dmc_step.py --task dmc-dog-walk --physics backend=mujoco    # (MJX dog compiles 4-15 min on CPU)
    python bench/dmc_step.py --envs 1,64,1024,4096 --steps 100 --physics backend=mjx  # GPU
    python bench/dmc_step.py --physics backend=mjx "backend=mjx max_geom_pairs=8 max_contact_points=16"

Each ``--physics`` entry is a space-separated list of ``DmcPhysicsConfig`` overrides ("" =
defaults: C MuJoCo). "first call s" is a fresh
env's reset plus its first rollout (compiling included); each steps/s is the fastest of
``--repeats`` timed repeats (this shared CPU's load moves the figures up to 2x between runs).
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import numpy as np
from timing import seconds_per_call

import a2a_jax
from a2a_jax.config import from_dict, merge, parse_overrides, to_dict
from a2a_jax.envs.dmc.env import DmcConfig, DmcPhysicsConfig, make_env, random_policy, rollout
from a2a_jax.tables import markdown_table


def physics_variant(overrides: str) -> DmcPhysicsConfig:
    """``"backend=mjx max_geom_pairs=8"`` -> DmcPhysicsConfig with those fields replaced."""
    return from_dict(DmcPhysicsConfig, merge(to_dict(DmcPhysicsConfig()), parse_overrides(overrides.split())))


def batched_rate(task: str, physics: DmcPhysicsConfig, n_envs: int, steps: int, repeats: int) -> tuple[float, float]:
    """(seconds of a fresh env's reset + first rollout, compile included; env steps/s of the
    fastest of ``repeats`` further rollouts) of ``steps`` batched env steps at ``n_envs``."""
    env = make_env(DmcConfig(task=task, physics=physics))
    key = jax.device_put(jax.random.PRNGKey(1))
    t0 = time.perf_counter()
    state = jax.block_until_ready(jax.device_put(env.reset(jax.random.PRNGKey(0), n_envs)))
    jax.block_until_ready(rollout(env, random_policy, state, key, steps))
    first = time.perf_counter() - t0
    seconds = seconds_per_call(lambda: rollout(env, random_policy, state, key, steps), repeats, best=True,
                               warmup=False)
    return first, n_envs * steps / seconds


def reference_rates(task: str, episodes: int, steps: int, repeats: int) -> tuple[float, float]:
    """Control steps/s of dm_control's ``env.step`` and of bare C MuJoCo on its physics
    (``mj_step`` × n_sub_steps + ``mj_step1`` in a Python loop: the engine's own cost, no
    observation or reward), one process, uniform random actions, over the first ``steps``
    steps of ``episodes`` episodes (the batched rollouts' phase), the fastest of ``repeats``
    such blocks, the two interleaved episode by episode; resets are not timed."""
    import mujoco

    from ports.dmc_ref import make_reference_env

    env = make_reference_env(task)
    rng = np.random.default_rng(0)
    best = [float("inf"), float("inf")]
    for _ in range(repeats):
        times = [0.0, 0.0]
        for e in range(2 * episodes):
            env.reset()
            actions = rng.uniform(-1, 1, (steps, env.action_spec().shape[0]))
            model, data, n_sub = env.physics.model.ptr, env.physics.data.ptr, env._n_sub_steps
            t0 = time.perf_counter()
            for a in actions:
                if e % 2 == 0:
                    env.step(a)
                else:
                    data.ctrl[:] = a
                    mujoco.mj_step(model, data, n_sub)
                    mujoco.mj_step1(model, data)
            times[e % 2] += time.perf_counter() - t0
        best = [min(b, t) for b, t in zip(best, times)]
    return episodes * steps / best[0], episodes * steps / best[1]


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    parser = argparse.ArgumentParser()
    parser.add_argument("--task", default="dmc-humanoid-walk")
    parser.add_argument("--envs", default="1,64")
    parser.add_argument("--steps", type=int, default=50, help="env steps per timed batched rollout (episode start)")
    parser.add_argument("--episodes", type=int, default=10, help="episodes of --steps steps for the one-process references")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats of each row: its fastest is reported")
    parser.add_argument("--physics", nargs="*", default=["backend=mujoco", "backend=mjx"],
                        help="DmcPhysicsConfig override sets to compare")
    args = parser.parse_args()
    device = jax.devices()[0].device_kind
    n_sub = make_env(DmcConfig(task=args.task, physics=DmcPhysicsConfig(backend="mujoco"))).n_sub_steps
    rows = [("what", "physics", "envs", "env steps/s", "physics steps/s", "first call s")]
    rates = reference_rates(args.task, args.episodes, args.steps, args.repeats)
    for label, rate in zip(("dm_control env (suite.load, 1 process)", "bare C MuJoCo loop on its physics (1 thread)"),
                           rates):
        rows.append((label, "-", "1", f"{rate:,.0f}", f"{n_sub * rate:,.0f}", "-"))
        print(rows[-1], flush=True)
    for overrides in args.physics:
        physics = physics_variant(overrides)
        for n in (int(x) for x in args.envs.split(",")):
            first, rate = batched_rate(args.task, physics, n, args.steps, args.repeats)
            host = physics.backend == "mujoco"
            what = f"C MuJoCo backend, {physics.threads or os.cpu_count()} threads" if host else f"MJX on {device}"
            rows.append((what, overrides or "default", str(n), f"{rate:,.0f}", f"{n_sub * rate:,.0f}", f"{first:.1f}"))
            print(rows[-1], flush=True)
    print(f"\n{args.task} (action repeat 1, {n_sub} physics steps per env step), device: {device}, "
          f"{os.cpu_count()} CPU cores, load average {os.getloadavg()[0]:.1f}")
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
