"""How much the MJX conversion changes DMC dynamics: CPU MuJoCo rolls the suite's model and the
converted one from the same dm_control states under the same random actions; prints the median
(over start states) of max |Δqpos| after k control steps, beside what a solver-only change and a
1e-6 velocity perturbation of the suite model do (the scale of chaotic growth). CPU only.

    python bench/dmc_divergence.py [--starts 5] [--steps 50]
"""

from __future__ import annotations

import argparse

import numpy as np

import a2a_jax
from a2a_jax.tables import markdown_table
from ports import dmc_mjx
from ports.dmc_ref import make_reference_env

CHECKPOINTS = (1, 5, 10, 25, 50)


def start_states(task: str, n: int, settle: int) -> list[tuple]:
    """dm_control resets (seeds 0..n-1), then ``settle`` zero-action steps (humanoid: land first)."""
    out = []
    for seed in range(n):
        env = make_reference_env(task, seed)
        env.reset()
        for _ in range(settle):
            env.step(np.zeros(env.action_spec().shape))
        d = env.physics.data
        out.append((d.qpos.copy(), d.qvel.copy(), d.act.copy()))
    return out


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    parser = argparse.ArgumentParser()
    parser.add_argument("--starts", type=int, default=5)
    parser.add_argument("--steps", type=int, default=50)
    args = parser.parse_args()
    options = dmc_mjx.ConvertOptions()
    marks = [k for k in CHECKPOINTS if k <= args.steps]
    rows = [("domain", "model vs suite (CPU MuJoCo)", *[f"step {k}" for k in marks])]
    for domain, task, settle in [("humanoid", "dmc-humanoid-walk", 40), ("dog", "dmc-dog-walk", 0)]:
        timing = dmc_mjx.suite_timing(domain)
        starts = start_states(task, args.starts, settle)
        nu = dmc_mjx.original_model(domain).nu
        actions = np.random.default_rng(0).uniform(-1, 1, (args.steps, nu))
        solver_only = dmc_mjx.original_model(domain)
        solver_only.opt.iterations, solver_only.opt.ls_iterations = options.solver_iterations, options.ls_iterations
        no_slip = dmc_mjx.original_model(domain)
        no_slip.opt.noslip_iterations = 0
        rng = np.random.default_rng(1)
        variants = [("converted (MJX model)", dmc_mjx.converted(domain, options)[0], 0.0),
                    (f"suite, solver {options.solver_iterations}/{options.ls_iterations} only", solver_only, 0.0),
                    ("suite, noslip off only", no_slip, 0.0),
                    ("suite, qvel + 1e-6 noise", dmc_mjx.original_model(domain), 1e-6)]
        for label, model, noise in variants:
            if label.startswith("suite, noslip") and dmc_mjx.original_model(domain).opt.noslip_iterations == 0:
                continue
            errors = np.array([dmc_mjx.divergence(domain, model, q, v, a, actions, timing.n_sub_steps,
                                                  qvel_offset=noise * rng.standard_normal(v.shape))["qpos_err"]
                               for q, v, a in starts])
            median = np.median(errors, axis=0)
            rows.append((domain, label, *[f"{median[k - 1]:.2g}" for k in marks]))
            print(rows[-1], flush=True)
    print(f"\nmedian over {args.starts} dm_control start states of max |qpos difference| (rad or m), random actions")
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
