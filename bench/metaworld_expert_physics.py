"""Which part of the MJX conversion changes a scripted expert's success: metaworld's own expert,
closed loop on CPU MuJoCo, from metaworld's seeded resets (the same post-reset state for every
model), on the original model, on the full conversion, and on the conversion with one of its
changes undone. Prints successes per model, the episodes won and lost against the original
(same initial state) and the two-sided exact McNemar p of that pairing. CPU only (no MJX: the conversion's dynamics without MJX's solver).

    python bench/metaworld_expert_physics.py [--task soccer] [--seeds 48] [--steps 500]
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

import a2a_jax
from a2a_jax.eval.paired import paired_success_p
from a2a_jax.tables import markdown_table
from ports.metaworld_mjx import ConvertOptions, convert, geom_name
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

GEOM_SHAPE = ("geom_type", "geom_dataid", "geom_size", "geom_pos", "geom_quat", "geom_margin", "geom_gap",
              "geom_rbound", "geom_aabb")


def reset_states(task: str, seeds: int) -> list[dict]:
    """metaworld's post-reset physics state for seeds 0 .. seeds-1 (original model)."""
    out = []
    for seed in range(seeds):
        env = make_reference_env(task, seed=seed, randomize=True)
        env.seeded_rand_vec = True
        env.reset()
        out.append(reference_state(env))
    return out


def first_success(task: str, model: mujoco.MjModel | None, state: dict, steps: int) -> int:
    """metaworld's expert from ``state`` on ``model`` (None: the original): 1-based first success, -1 none."""
    env = make_reference_env(task, randomize=False)
    env.reset()
    if model is not None:
        simulate_model(env, model)
    load_state(env, state)
    policy, obs = reference_policy(task), env._get_obs()
    for t in range(steps):
        obs, _, _, _, info = env.step(reference_expert_action(env, policy, obs))
        if info["success"]:
            return t + 1
    return -1


def undo_geoms(model: mujoco.MjModel, original: mujoco.MjModel, names: list[str]) -> mujoco.MjModel:
    """A copy of the converted ``model`` whose geoms ``names`` (``convert``'s report) have the original's shape and margin."""
    out = model.__copy__()
    ids = [g for g in range(original.ngeom) if geom_name(original, g) in names]
    for field in GEOM_SHAPE:
        getattr(out, field)[ids] = getattr(original, field)[ids]
    return out


def variants(task: str) -> dict[str, mujoco.MjModel | None]:
    xml = task_constants(task)["xml"]
    workspace = reset_workspace(task)
    full, report = convert(xml, ConvertOptions(physics_only=False), workspace)
    original = mujoco.MjModel.from_xml_path(xml)
    solver = full.__copy__()
    solver.opt.iterations, solver.opt.ls_iterations = original.opt.iterations, original.opt.ls_iterations
    out = {"original": None, "converted (MJX's model)": full,
           f"converted, solver iterations {original.opt.iterations}/{original.opt.ls_iterations} (original's)": solver,
           "converted, pairs not culled": convert(xml, ConvertOptions(physics_only=False, cull_clearance=-1))[0],
           "converted, robot self/floor pairs kept": convert(
               xml, ConvertOptions(physics_only=False, exclude_robot_self=False, exclude_robot_floor=False), workspace)[0]}
    for kind in ("mesh->box", "margin->size", "cylinder->capsule", "cylinder->box"):
        if report[kind]:
            out[f"converted, {kind} undone ({', '.join(n.split('@')[-1] for n in report[kind])})"] = \
                undo_geoms(full, original, report[kind])
    return out


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    parser = argparse.ArgumentParser()
    parser.add_argument("--task", default="soccer")
    parser.add_argument("--seeds", type=int, default=48)
    parser.add_argument("--steps", type=int, default=500)
    args = parser.parse_args()
    states = reset_states(args.task, args.seeds)
    rows, base = [("model (CPU MuJoCo)", "successes", "mean first success", "won / lost vs original", "McNemar p")], None
    for name, model in variants(args.task).items():
        firsts = np.array([first_success(args.task, model, s, args.steps) for s in states])
        ok = firsts > 0
        base = ok if base is None else base
        rows.append((name, f"{ok.sum()}/{args.seeds}", f"{firsts[ok].mean():.0f}" if ok.any() else "-",
                     f"{(ok & ~base).sum()} / {(~ok & base).sum()}",
                     f"{paired_success_p(ok, base):.3f}"))
        print(*rows[-1], flush=True)
    print(f"\n{args.task}: metaworld's expert, {args.steps} steps, seeded resets 0..{args.seeds - 1}, CPU MuJoCo")
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
