"""Reference rollouts and state transfer for MetaWorld parity tests."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from a2a_jax.envs.metaworld.env import MetaWorldConfig, PhysicsConfig
from a2a_jax.envs.metaworld.env import make_env as make_any_env
from a2a_jax.envs.metaworld.sim import ModelEdits
from ports.metaworld_ref import (
    load_state,
    make_reference_env,
    reference_expert_action,
    reference_policy,
    reference_state,
)


def make_env(task: str, **physics):
    """The MJX env of ``task``, ``physics`` overriding ``PhysicsConfig`` fields (these harnesses
    test the MJX port; the C backend's own test is test_metaworld_host.py)."""
    return make_any_env(MetaWorldConfig(task=task, physics=PhysicsConfig(backend="mjx", **physics)))


def reference_rollout(task: str, seed: int, steps: int):
    """Rolls the goal-hidden reference env under its scripted policy (fed the true goal, since
    some policies read it) and records every post-step state with obs, action, reward, info."""
    env = make_reference_env(task, seed=seed, randomize=True)
    # re-draws at reset come from numpy's global RNG unless seeded_rand_vec: make them the seed's
    env.seeded_rand_vec = True
    policy = reference_policy(task)
    obs, _ = env.reset()
    records = []
    tv_names = make_env(task).task.all_reference_vars()
    for _ in range(steps):
        action = reference_expert_action(env, policy, obs).astype(np.float32)
        obs, reward, _, _, info = env.step(action)
        records.append({"state": reference_state(env), "obs": obs.copy(), "action": action,
                        "reward": float(reward), "info": dict(info),
                        "task_vars": {k: np.asarray(getattr(env, a), np.float64) for k, a in tv_names.items()}})
    return records


def reference_expert_from_states(task: str, state, steps: int) -> np.ndarray:
    """metaworld's scripted expert on CPU MuJoCo (the original model), one episode from each env
    of a batched MJX ``State``: its physics state, model edits and task variables are moved into a
    reference env (the reverse of :func:`compare`'s transfer). Returns (B,) 1-based first-success
    env steps, -1 where none within ``steps``. Checks that each moved state gives the reference the
    MJX observation, reward and success, so a task variable left stale would fail loudly."""
    mjx_env = make_env(task)
    tv_names = mjx_env.task.all_reference_vars()
    ref, policy = make_reference_env(task, randomize=False), reference_policy(task)
    action = np.zeros(4, np.float32)
    one = jax.tree_util.tree_map(lambda x: np.asarray(x), state)
    mjx_eval = jax.jit(jax.vmap(lambda d, tv, o: mjx_env.task.evaluate(mjx_env.sim, d, tv, o, jnp.asarray(action))))
    mjx_reward, mjx_info = mjx_eval(state.data, state.task_vars, state.obs)
    firsts = []
    for i in range(one.obs.shape[0]):
        ref.reset()
        load_state(ref, {"body_pos": one.edits.body_pos[i], "site_pos": one.edits.site_pos[i],
                         **{f: getattr(one.data, f)[i] for f in ("qpos", "qvel", "mocap_pos", "mocap_quat", "ctrl")}})
        for key, attr in tv_names.items():
            setattr(ref, attr, np.asarray(one.task_vars[key][i], np.float64))
        obs = ref._get_obs()
        np.testing.assert_allclose(obs, one.obs[i], atol=1e-4, err_msg=f"{task} env {i}: moved observation")
        reward, info = ref.evaluate_state(obs, action)
        np.testing.assert_allclose([reward, info["success"]], [mjx_reward[i], mjx_info["success"][i]], atol=1e-3,
                                   err_msg=f"{task} env {i}: reward, success of the moved state")
        first = -1
        for t in range(steps):
            obs, _, _, _, info = ref.step(reference_expert_action(ref, policy, obs))
            if info["success"]:
                first = t + 1
                break
        firsts.append(first)
    return np.asarray(firsts)


def stack(records):
    """List of records -> dict of stacked arrays (leading record axis)."""
    return jax.tree_util.tree_map(lambda *x: np.stack(x), *records)


def _float64(tree):
    return jax.tree_util.tree_map(
        lambda x: x.astype(jnp.float64) if isinstance(x, jax.Array) and jnp.issubdtype(x.dtype, jnp.floating) else x,
        tree)


@functools.cache
def evaluator(task: str):
    """jitted (batched) ``(state, prev_frame, obs, action, task_vars) -> (our_obs, reward, info)``
    on reference physics states, through our kinematics only.

    Evaluated in float64 (call it under ``jax.enable_x64(True)``, as :func:`compare` does): some
    v3 rewards are ill-conditioned (the gripper-caging margins divide by differences of pad
    positions that can be ~1e-3), so float32 kinematics (~4e-7 m error on the pads) moves them by
    more than 1e-4 on a few states; float64 checks the arithmetic of the port itself."""
    env = make_env(task)
    sim = dataclasses.replace(env.sim, model=_float64(env.sim.model))

    def one(state, prev_frame, ref_obs, action, task_vars):
        data = sim.initial_data().replace(qpos=state["qpos"], qvel=state["qvel"],
                                          mocap_pos=state["mocap_pos"], mocap_quat=state["mocap_quat"])
        edits = ModelEdits(body_pos=state["body_pos"], site_pos=state["site_pos"])
        data = sim.kinematics(edits, data)
        obs = env._observe(data, prev_frame)
        tv = {**task_vars, **env._pad_vars()}
        reward, info = env.task.evaluate(sim, data, tv, ref_obs, action)
        return obs, reward, info

    return jax.jit(jax.vmap(one))


def compare(task: str, records):
    """Returns (our_obs, ref_obs, our_reward, ref_reward, our_info, ref_info) as arrays."""
    batch = stack(records)
    with jax.enable_x64(True):
        state = {k: jnp.asarray(v, jnp.float64) for k, v in batch["state"].items()}
        ref_obs = np.asarray(batch["obs"], np.float64)
        obs, reward, info = evaluator(task)(state, jnp.asarray(ref_obs[:, 18:36]), jnp.asarray(ref_obs),
                                            jnp.asarray(batch["action"], jnp.float64),
                                            {k: jnp.asarray(v) for k, v in batch["task_vars"].items()})
    ref_info = {k: np.asarray([r["info"][k] for r in records], np.float64) for k in info}
    return np.asarray(obs), ref_obs, np.asarray(reward), np.asarray(batch["reward"]), \
        {k: np.asarray(v) for k, v in info.items()}, ref_info
