"""The JAX experts succeed in MJX as metaworld's experts do on CPU MuJoCo from the same initial
states, and the env flags bad input. CI runs one task on 10 envs for 150 steps (its expert
finishes within about 95); ``pytest -m slow`` runs the other thirteen on 30 envs for metaworld's
whole 500-step episode, where one flipped episode is 3.3 points, inside the 5-point tolerance,
and all fourteen again with the faster contact cap (``max_contact_points=8``) as their physics.

Two-sided: MJX may be neither worse nor better than metaworld beyond chance. The episodes are
paired (same initial states), so the test is exact McNemar: of the pairs where exactly one side
succeeds, the count MJX wins is Binomial(n, 1/2) if neither is easier; p < ``ALPHA`` fails."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from metaworld_harness import make_env, reference_expert_from_states

from a2a_jax.envs.metaworld.rollout import expert_policy, first_success, rollout
from a2a_jax.envs.metaworld.tasks import task_names
from a2a_jax.eval.paired import paired_success_p as paired_p

N_SEEDS, STEPS = 10, 150  # CI tasks
SLOW_SEEDS = 30  # other tasks, whole episodes
CI_TASKS = ("drawer-open",)
ALPHA = 0.01  # two-sided significance of a success-rate difference


PHYSICS = {"default": {}, "contact-cap-8": {"max_contact_points": 8}}  # PhysicsConfig overrides


def _in_ci(task: str, physics: str) -> bool:
    return task in CI_TASKS and physics == "default"


def _params():
    return [pytest.param(t, p, id=f"{t}-{p}", marks=() if _in_ci(t, p) else pytest.mark.slow)
            for p in PHYSICS for t in task_names()]


@pytest.mark.parametrize("task, physics", _params())
def test_mjx_expert_success_matches_reference(task, physics, record_property):
    env = make_env(task, **PHYSICS[physics])
    n_envs, steps = (N_SEEDS, STEPS) if _in_ci(task, physics) else (SLOW_SEEDS, env.max_path_length)
    state = env.reset(jax.random.PRNGKey(0), n_envs)
    _, trace = rollout(env, expert_policy(task), state, steps)
    first = first_success(trace["success"])
    # paired: metaworld's expert and physics from the same initial states (positions, hand pose)
    ref_first = reference_expert_from_states(task, state, steps)
    mjx_rate, ref_rate = (first > 0).mean(), (ref_first > 0).mean()
    record_property("first_success", {"mjx": first.tolist(), "reference": ref_first.tolist()})  # --junitxml
    assert mjx_rate >= ref_rate - 0.05, \
        f"{task}: MJX {mjx_rate:.0%} vs reference {ref_rate:.0%}; first successes MJX {first}, reference {ref_first}"
    p = paired_p(first > 0, ref_first > 0)
    assert p >= ALPHA, f"{task}: MJX {mjx_rate:.0%} vs reference {ref_rate:.0%} differ beyond chance (McNemar p = {p:.4f})"
    assert not bool(np.asarray(trace["success"]).all()), "success from step 1 means a broken reward"


def test_paired_p_flags_a_one_sided_difference_only():
    rng = np.random.default_rng(0)
    a = rng.random(48) < 0.8
    assert paired_p(a, a) == 1.0
    better = a.copy()
    better[~a] = True  # every episode a failed, b succeeds: ~10 discordant pairs, all one way
    assert paired_p(better, a) < ALPHA and paired_p(a, better) < ALPHA
    flip = a.copy()
    flip[np.nonzero(a)[0][:3]], flip[np.nonzero(~a)[0][:3]] = False, True  # 3 each way: chance
    assert paired_p(flip, a) > 0.5


def test_nonfinite_state_is_flagged_and_frozen():
    task = CI_TASKS[0]
    env = make_env(task)
    state = env.reset(jax.random.PRNGKey(0), N_SEEDS)
    poisoned = state.replace(data=state.data.replace(qvel=state.data.qvel.at[0].set(jnp.nan)))
    final, trace = rollout(env, expert_policy(task), poisoned, STEPS)  # same compiled scan as above
    nonfinite = np.asarray(final.nonfinite)
    assert nonfinite[0] and not nonfinite[1:].any()
    np.testing.assert_array_equal(np.asarray(trace["reward"])[:, 0], 0.0)
    assert np.isfinite(np.asarray(final.obs)).all()
    assert np.asarray(trace["reward"])[:, 1:].std() > 0


def test_bad_input_errors():
    with pytest.raises(KeyError, match="valid tasks: .*drawer-open"):
        make_env("drawer-opne")
    env = make_env(CI_TASKS[0])
    state = jax.eval_shape(lambda k: env._reset(k, 3), jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match=r"action must have shape \(3, 4\)"):
        jax.eval_shape(env.step, state, jnp.zeros((3, 3)))
