"""The C MuJoCo backend (physics.backend=mujoco): metaworld's own dynamics under our JAX reset,
observation, reward and expert; same State and API as the MJX backend."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a2a_jax.envs.metaworld.env import MetaWorldConfig, PhysicsConfig, make_env
from a2a_jax.envs.metaworld.rollout import expert_policy, first_success, rollout
from a2a_jax.errors import UserError
from ports.metaworld_ref import load_exact_state, make_reference_env, reference_expert_action, reference_policy
from ports.mujoco_host import merge

TASKS = ("drawer-open", "soccer", "door-open", "window-close")  # slides, free ball + pad contacts, hinge, slide
N_ENVS, STEPS = 3, 60


def host_env(task: str):
    return make_env(MetaWorldConfig(task=task, physics=PhysicsConfig(backend="mujoco")))


def exact_of(data) -> np.ndarray:
    """(B, nstate) float64 integration states carried by a batched HostData."""
    return np.ascontiguousarray(np.asarray(data.exact)).view(np.float64)


def to_reference(env, state, i: int):
    """A reference env holding env ``i`` of ``state``: its exact physics state, model edits and
    task variables."""
    ref = make_reference_env(env.name, randomize=False)
    ref.reset()
    physics = env.sim.physics
    body_pos = merge(physics.body_pos0, np.asarray(state.edits.body_pos[i]))
    site_pos = merge(physics.site_pos0, np.asarray(state.edits.site_pos[i]))
    load_exact_state(ref, exact_of(state.data)[i], body_pos, site_pos)
    for key, attr in env.task.all_reference_vars().items():
        setattr(ref, attr, np.asarray(state.task_vars[key][i], np.float64))
    return ref


@pytest.mark.parametrize("task", TASKS)
def test_rollout_equals_metaworld_dynamics(task):
    """From the same state, under the same actions (metaworld's scripted expert, read from the
    reference's observations), qpos and obs stay within 1e-6 of metaworld's own env for 60 env
    steps, and reward / success are the reference's."""
    env = host_env(task)
    state = env.reset(jax.random.key(3), N_ENVS)
    refs = [to_reference(env, state, i) for i in range(N_ENVS)]
    policy = reference_policy(task)
    ref_obs = [r._get_obs() for r in refs]
    for t in range(STEPS):
        actions = np.stack([reference_expert_action(r, policy, o) for r, o in zip(refs, ref_obs)]).astype(np.float32)
        state = env.step(state, jnp.asarray(actions))
        qpos = exact_of(state.data)[:, env.sim.physics.layout["qpos"]]
        for i, r in enumerate(refs):
            obs, reward, _, _, info = r.step(actions[i])
            ref_obs[i] = obs
            np.testing.assert_allclose(qpos[i], r.data.qpos, rtol=0, atol=1e-6, err_msg=f"{task} env {i} step {t}: qpos")
            np.testing.assert_allclose(np.asarray(state.obs[i]), obs, rtol=0, atol=1e-6, err_msg=f"{task} env {i} step {t}: obs")
            np.testing.assert_allclose(float(state.reward[i]), reward, rtol=1e-5, atol=1e-5, err_msg=f"{task} step {t}")
            assert bool(state.success[i]) == bool(info["success"]), (task, i, t)
            assert float(state.info["grasp_success"][i]) == float(info["grasp_success"]), (task, i, t)


def test_same_state_structure_as_mjx():
    """Both backends give the same State fields, shapes and dtypes (only ``data`` differs)."""
    host = jax.eval_shape(lambda k: host_env("drawer-open")._reset(k, 2), jax.random.key(0))
    mjx = make_env(MetaWorldConfig(task="drawer-open", physics=PhysicsConfig(backend="mjx")))
    traced = jax.eval_shape(lambda k: mjx._reset(k, 2), jax.random.key(0))
    strip = lambda s: jax.tree.map(lambda x: (x.shape, x.dtype), s.replace(data=None))
    assert strip(host) == strip(traced)
    for field in ("qpos", "qvel", "mocap_pos", "mocap_quat", "xpos", "site_xpos"):
        assert getattr(host.data, field).shape == getattr(traced.data, field).shape, field


def test_expert_succeeds_and_state_is_reusable():
    """The JAX expert solves drawer-open in a jitted scan; stepping twice from one state gives
    the same result (the state is a value: nothing lives in the host pool between calls)."""
    env = host_env("drawer-open")
    state = env.reset(jax.random.key(0), 4)
    final, trace = rollout(env, expert_policy("drawer-open"), state, 150)
    assert (first_success(trace["success"]) > 0).all()
    a = jnp.full((4, 4), 0.3)
    one, two = env.step(state, a), env.step(state, a)
    np.testing.assert_array_equal(np.asarray(one.data.exact), np.asarray(two.data.exact))
    assert env.render(final).shape == (4, 128, 128, 3)


def test_backend_names():
    assert MetaWorldConfig(task="reach").physics.backend == "mujoco"  # on every device (BackendConfig)
    for name in ("bullet", "auto"):
        with pytest.raises(UserError, match=f"physics.backend '{name}'.*mujoco"):
            make_env(MetaWorldConfig(task="reach", physics=PhysicsConfig(backend=name)))


def test_nonfinite_state_is_flagged_and_frozen():
    env = host_env("drawer-open")
    state = env.reset(jax.random.key(0), 3)
    poisoned = state.replace(data=state.data.replace(qvel=state.data.qvel.at[0].set(jnp.nan)))
    out = env.step(poisoned, jnp.zeros((3, 4)))
    assert np.asarray(out.nonfinite).tolist() == [True, False, False]
    assert float(out.reward[0]) == 0.0 and np.isfinite(np.asarray(out.obs)).all()
    np.testing.assert_array_equal(np.asarray(out.obs[0]), np.asarray(state.obs[0]))


def test_reset_under_x64_is_refused_in_one_line():
    env = host_env("drawer-open")
    with jax.enable_x64(True), pytest.raises(UserError, match="drawer-open: envs run in float32"):
        env.reset(jax.random.key(0), 1)


@pytest.mark.parametrize("task", ("window-close", "drawer-open"))
def test_reset_observation_is_the_post_kinematics_one_not_metaworlds_stale_one(task):
    """Both backends observe the reset state after its kinematics (one ``reset_one``); metaworld's
    own reset returns, on 5 tasks, an observation computed before its last ``mj_forward``
    (docs/metaworld_port.md, "The reset observation")."""
    import mujoco

    env = host_env(task)
    state = env.reset(jax.random.key(3), 2)
    for i in range(2):
        np.testing.assert_allclose(np.asarray(state.obs[i]), to_reference(env, state, i)._get_obs(), rtol=0, atol=1e-6)
    ref = make_reference_env(task, seed=0)
    ref.seeded_rand_vec = True
    stale, _ = ref.reset()
    mujoco.mj_forward(ref.model, ref.data)
    gap = np.abs(stale[:18] - ref._get_obs()[:18])
    assert gap.max() > 0.03 and np.nonzero(gap > 1e-3)[0].min() >= 4  # the object entries, not the hand
