"""One way for the RL code to reach every batched env: ``make_task_env(task)``.

All envs share the API of :mod:`a2a_jax.envs.metaworld.env`: ``reset(key, n) -> State``,
jitted ``step(State, action)``, un-jitted ``step_batched`` (for use inside jit), ``render(State,
config)``; ``State`` has ``obs`` (B, D), ``reward`` (B,), ``truncated`` (B,) and, where the task
defines it, ``success`` (B,).

Names: ``pointmass`` (a2a_jax.envs.pointmass), ``dmc-<domain>-<task>`` (a2a_jax.envs.dmc.env), any
other name a MetaWorld task (``door-open`` or ``metaworld-door-open``).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp


def domain_of(task: str) -> str:
    """"metaworld" | "dmc" | "pointmass"."""
    if task == "pointmass":
        return "pointmass"
    return "dmc" if task.startswith("dmc-") else "metaworld"


def make_task_env(task: str):
    domain = domain_of(task)
    if domain == "pointmass":
        from a2a_jax.envs.pointmass import make_env

        return make_env()
    if domain == "dmc":
        try:
            from a2a_jax.envs.dmc.env import make_env
        except ImportError as e:
            raise ValueError(f"task {task!r} needs the MJX DMC envs (a2a_jax.envs.dmc), not importable here: {e}") from e
        return make_env(task)
    from a2a_jax.envs.metaworld.env import make_env

    return make_env(task.removeprefix("metaworld-"))


def action_dim(env) -> int:
    dim = getattr(env, "action_dim", None)
    if dim is None:
        from a2a_jax.envs.metaworld.env import ACTION_DIM, MetaWorldEnv

        if not isinstance(env, MetaWorldEnv):
            raise ValueError(f"env {env!r} has no action_dim")
        dim = ACTION_DIM
    return int(dim)


def success_of(state) -> jax.Array:
    """(B,) float32 success at this step; zeros for tasks without a success signal."""
    success = getattr(state, "success", None)
    return jnp.zeros_like(state.reward) if success is None else success.astype(jnp.float32)


@functools.partial(jax.jit, static_argnums=(0, 3))
def step_repeat(env, state, action, repeat: int):
    """``repeat`` env steps with one action (action repeat). Returns the final state, the summed
    reward (B,) and the last step's success (B,) (the official wrappers' semantics)."""
    action = jnp.clip(action, -1.0, 1.0)

    def body(carry, _):
        s, r = carry
        s = env.step_batched(s, action)
        return (s, r + s.reward), None

    (state, reward), _ = jax.lax.scan(body, (state, jnp.zeros_like(state.reward)), None, length=repeat)
    return state, reward, success_of(state)


def first_env(state, n: int = 1):
    """The first ``n`` envs of a batched state (for rendering a few rollouts)."""
    return jax.tree.map(lambda x: x[:n] if hasattr(x, "shape") and x.ndim > 0 else x, state)


def obs_dim(env) -> int:
    """The observation width of ``env``: its ``obs_dim``, else the shape of its reset (traced, not run)."""
    dim = getattr(env, "obs_dim", None)
    if dim is None:
        dim = jax.eval_shape(lambda key: env.reset(key, 1), jax.random.key(0)).obs.shape[-1]
    return int(dim)


def step_limit(env) -> int:
    """Env steps an episode may last: ``max_path_length`` (MetaWorld, point mass) or ``episode_length``
    (DMC control steps)."""
    limit = getattr(env, "max_path_length", None) or getattr(env, "episode_length", None)
    if limit is None:
        raise ValueError(f"env {env!r} has neither max_path_length nor episode_length")
    return int(limit)


class ActionRepeatEnv:
    """``env`` as TD-MPC acts in it: one :meth:`step` = ``repeat`` env steps of one action
    (:func:`step_repeat`; ``reward`` their sum, ``success`` the last step's); ``reset``,
    ``render`` and every other attribute are ``env``'s."""

    def __init__(self, env, repeat: int):
        if repeat < 1:
            raise ValueError(f"action repeat must be >= 1, got {repeat}")
        self.env, self.repeat = env, repeat

    def step(self, state, action):
        state, reward, _ = step_repeat(self.env, state, action, self.repeat)
        return state.replace(reward=reward)

    def __getattr__(self, name):
        return getattr(self.env, name)
