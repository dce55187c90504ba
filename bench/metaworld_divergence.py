"""How much the MJX conversion changes MetaWorld's dynamics: CPU MuJoCo replays metaworld's
expert actions (recorded on the original model) open loop on the converted models, from the
same post-reset state, and prints the median over seeds of the largest hand and object position
gaps (cm, observation slots 0:3 and 4:7) within k env steps. Beside it, the original model with
a 1e-6 velocity nudge shows how fast contact chaos alone grows. CPU only.

    python bench/metaworld_divergence.py [--tasks drawer-open,door-open] [--seeds 5] [--steps 150]
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

import a2a_jax
from a2a_jax.envs.metaworld.tasks import task_names
from a2a_jax.tables import markdown_table
from ports.metaworld_mjx import ConvertOptions, convert
from ports.metaworld_ref import (
    load_state,
    make_reference_env,
    reference_expert_action,
    reference_policy,
    reference_state,
    reset_workspace,
    simulate_model,
    task_constants,
)

CHECKPOINTS = (10, 50, 150)


def expert_run(task: str, seed: int, steps: int):
    """metaworld's expert on the original model: (post-reset state, actions (T, 4), obs (T, 39))."""
    env = make_reference_env(task, seed=seed, randomize=True)
    env.seeded_rand_vec = True
    obs, _ = env.reset()
    state = reference_state(env)
    policy, actions, trace = reference_policy(task), [], []
    for _ in range(steps):
        actions.append(reference_expert_action(env, policy, obs).astype(np.float32))
        obs, *_ = env.step(actions[-1])
        trace.append(obs)
    return state, np.array(actions), np.array(trace)


def replay(task: str, model: mujoco.MjModel | None, state: dict, actions, nudge: float = 0.0):
    """The recorded ``actions`` open loop from ``state`` on ``model`` (None: the original)."""
    env = make_reference_env(task, randomize=False)
    env.reset()
    if model is not None:
        simulate_model(env, model)
    load_state(env, state)
    env.data.qvel[:] += nudge
    return np.array([env.step(a)[0] for a in actions])


def gaps_cm(trace, reference) -> tuple[np.ndarray, np.ndarray]:
    """Running maxima (T,) of the hand and object position gaps, in cm."""
    hand = np.linalg.norm(trace[:, 0:3] - reference[:, 0:3], axis=1)
    obj = np.linalg.norm(trace[:, 4:7] - reference[:, 4:7], axis=1)
    return 100 * np.maximum.accumulate(hand), 100 * np.maximum.accumulate(obj)


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    parser = argparse.ArgumentParser()
    parser.add_argument("--tasks", default=",".join(task_names()))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=max(CHECKPOINTS))
    args = parser.parse_args()
    checkpoints = [k for k in CHECKPOINTS if k <= args.steps]
    header = ["task", "model"] + [f"hand / object, {k} steps" for k in checkpoints]
    rows = [tuple(header)]
    for task in args.tasks.split(","):
        xml = task_constants(task)["xml"]
        variants = {"original, qvel + 1e-6": (None, 1e-6),
                    "converted": (convert(xml, ConvertOptions(physics_only=False, cull_clearance=-1))[0], 0.0),
                    "converted + pair culling": (convert(xml, ConvertOptions(physics_only=False),
                                                         reset_workspace(task))[0], 0.0)}
        gaps = {name: [] for name in variants}
        for seed in range(args.seeds):
            state, actions, reference = expert_run(task, seed, args.steps)
            for name, (model, nudge) in variants.items():
                gaps[name].append(gaps_cm(replay(task, model, state, actions, nudge), reference))
        for name, runs in gaps.items():
            hand, obj = np.median([r[0] for r in runs], axis=0), np.median([r[1] for r in runs], axis=0)
            rows.append((task, name, *(f"{hand[k - 1]:.2f} / {obj[k - 1]:.2f}" for k in checkpoints)))
        print(*rows[-3:], sep="\n", flush=True)
    print(f"\nmedian over {args.seeds} seeds of the largest gap (cm) to metaworld's own rollout, same actions, CPU MuJoCo")
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
