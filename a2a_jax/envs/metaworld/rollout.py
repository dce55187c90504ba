"""Batched rollouts of a policy in a MetaWorld env, as one jitted ``lax.scan``."""

from __future__ import annotations

import functools
from typing import Callable

import jax
import numpy as np

from a2a_jax.envs.base import State
from a2a_jax.envs.metaworld.env import MetaWorldEnv
from a2a_jax.envs.metaworld.experts import expert_action


@functools.cache
def expert_policy(task: str) -> Callable[[State], jax.Array]:
    """The scripted expert as ``policy(state) -> action (B, 4)``; it is shown the true goal
    (the observation hides it, and some scripts need it)."""
    return lambda state: expert_action(task, state.obs, goal=state.task_vars["target_pos"])


@functools.partial(jax.jit, static_argnums=(0, 1, 3))
def _scan(env: MetaWorldEnv, policy, state: State, steps: int):
    def body(s, _):
        s = env.step(s, policy(s))
        return s, (s.data.qpos, s.data.mocap_pos, s.success, s.reward)

    return jax.lax.scan(body, state, None, length=steps)


def rollout(env: MetaWorldEnv, policy, state: State, steps: int):
    """Runs ``steps`` env steps from ``state``; returns ``(final_state, trace)`` where ``trace``
    holds per-step ``qpos`` (T, B, nq), ``mocap_pos`` (T, B, 1, 3), ``success`` (T, B),
    ``reward`` (T, B). ``policy`` must be hashable (jit static), e.g. from :func:`expert_policy`."""
    final, (qpos, mocap, success, reward) = _scan(env, policy, state, steps)
    return final, {"qpos": qpos, "mocap_pos": mocap, "success": success, "reward": reward}


def first_success(success) -> np.ndarray:
    """(T, B) bool -> (B,) 1-based env step of first success, -1 where never."""
    success = np.asarray(success)
    hit = success.any(0)
    return np.where(hit, success.argmax(0) + 1, -1)

