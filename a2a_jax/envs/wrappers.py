"""Env wrappers (brax / mujoco_playground style): an :class:`~a2a_jax.envs.base.Env` whose
``step`` does more; every other attribute is the wrapped env's."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from a2a_jax.envs.base import Env, State


class ActionRepeat(Env):
    """One :meth:`step` = ``repeat`` steps of ``env`` with one action, clipped to [-1, 1]:
    ``reward`` their sum, ``success``/``truncated``/``info`` the last step's, ``steps`` counts
    ``env``'s steps (the official TD-MPC wrappers' semantics). Build with :func:`action_repeat`."""

    def __init__(self, env, repeat: int):
        if repeat < 1:
            raise ValueError(f"action repeat must be >= 1, got {repeat}")
        self.env, self.repeat = env, repeat
        super().__init__()
        self.reset = env.reset  # the wrapped env's compiled reset: a reset is the same with or without the repeat

    def reset_one(self, key: jax.Array) -> State:
        return self.env.reset_one(key)

    def step_one(self, state: State, action) -> State:
        return self._repeat(self.env.step_one, state, action)

    def _step(self, state: State, action) -> State:  # the wrapped env's batched steps (its shape check)
        return self._repeat(self.env.step, state, action)

    def _repeat(self, step, state: State, action) -> State:
        action = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)

        def body(carry, _):
            s, total = carry
            s = step(s, action)
            return (s, total + s.reward), None

        (state, reward), _ = jax.lax.scan(body, (state, jnp.zeros_like(state.reward)), None, length=self.repeat)
        return state.replace(reward=reward)

    def render(self, state: State, config=None):
        return self.env.render(state, config)

    def default_render_config(self):
        return self.env.default_render_config()

    def __getattr__(self, name):
        return getattr(self.env, name)


@functools.cache
def action_repeat(env, repeat: int) -> ActionRepeat:
    """``env`` under an action repeat of ``repeat``, one wrapper (and its compiled step) per pair."""
    return ActionRepeat(env, repeat)
