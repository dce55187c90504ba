"""DMC env throughput: batched MJX env steps (random actions inside one jitted scan) at given env
counts, beside CPU dm_control (its own ``env.step``, one process) and CPU MuJoCo on the
converted model, in the same run. Prints a markdown table.

    python bench/dmc_step.py                                       # CPU, small sizes
    python bench/dmc_step.py --task dmc-dog-walk
    python bench/dmc_step.py --envs 1,64,1024,4096 --steps 100     # GPU
"""

from __future__ import annotations

import argparse
import time

import a2a_jax  # noqa: F401  (XLA flags, MUJOCO_GL, compile cache)
import jax
import numpy as np

from a2a_jax.envs.dmc.env import make_env, random_policy, rollout
from a2a_jax.report import markdown_table


def mjx_rate(task: str, n_envs: int, steps: int) -> tuple[float, float]:
    """(compile seconds, env steps/s) of ``steps`` batched env steps at ``n_envs``."""
    env = make_env(task)
    state = jax.device_put(env.reset(jax.random.PRNGKey(0), n_envs))
    key = jax.device_put(jax.random.PRNGKey(1))
    t0 = time.perf_counter()
    jax.block_until_ready(rollout(env, random_policy, state, key, steps))
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(rollout(env, random_policy, state, key, steps))
    return compile_s, n_envs * steps / (time.perf_counter() - t0)


def dm_control_rate(task: str, steps: int) -> float:
    from ports.dmc_ref import make_reference_env

    env = make_reference_env(task)
    env.reset()
    nu = env.action_spec().shape[0]
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, nu))
    t0 = time.perf_counter()
    for a in actions:
        if env.step(a).last():
            env.reset()
    return steps / (time.perf_counter() - t0)


def mujoco_rate(task: str, steps: int) -> float:
    """CPU MuJoCo (C, one thread) control steps/s on the converted model."""
    import mujoco

    env = make_env(task)
    model, data = env.mj_model, mujoco.MjData(env.mj_model)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, model.nu))
    t0 = time.perf_counter()
    for a in actions:
        data.ctrl[:] = a
        mujoco.mj_step(model, data, env.n_sub_steps)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--task", default="dmc-humanoid-walk")
    parser.add_argument("--envs", default="1,4")
    parser.add_argument("--steps", type=int, default=10, help="env steps per timed MJX rollout")
    parser.add_argument("--cpu-steps", type=int, default=300, help="control steps for the CPU references")
    args = parser.parse_args()
    device = jax.devices()[0].device_kind
    n_sub = make_env(args.task).n_sub_steps
    rows = [("what", "envs", "env steps/s", "physics steps/s", "compile s")]
    for label, rate in [("CPU dm_control (suite model, 1 process)", dm_control_rate(args.task, args.cpu_steps)),
                        ("CPU MuJoCo (converted model, 1 thread)", mujoco_rate(args.task, args.cpu_steps))]:
        rows.append((label, "1", f"{rate:,.0f}", f"{n_sub * rate:,.0f}", "-"))
        print(rows[-1], flush=True)
    for n in (int(x) for x in args.envs.split(",")):
        compile_s, rate = mjx_rate(args.task, n, args.steps)
        rows.append((f"MJX on {device}", str(n), f"{rate:,.0f}", f"{n_sub * rate:,.0f}", f"{compile_s:.0f}"))
        print(rows[-1], flush=True)
    print(f"\n{args.task} (action repeat 1, {n_sub} physics steps per env step), device: {device}")
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
