"""The one env interface of every suite (MetaWorld, DMC, the point mass): a batched, brax-style
env with ``reset(key, n_envs) -> State`` and ``step(State, action (B, A)) -> State``, jitted,
and one shared :class:`State`.

A suite subclasses :class:`Env`, writing ``reset_one(key) -> State`` and ``step_one(State,
action (A,)) -> State`` for a single env and ``render``; :class:`Env` vmaps and jits them and checks
action shapes.
"""

from __future__ import annotations

import abc
import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from a2a_jax.config import setting


@struct.dataclass
class State:
    """Batched env state; every leaf has a leading env axis (B, ...)."""

    data: Any  # the physics backend's state (mjx.Data, or the C MuJoCo backend's HostData)
    obs: jax.Array  # (B, obs_dim) float32
    reward: jax.Array  # (B,) float32, of the last step
    success: jax.Array  # (B,) bool at this step; always False where the suite has no success signal
    truncated: jax.Array  # (B,) bool: the episode reached ``max_path_length`` env steps
    nonfinite: jax.Array  # (B,) bool: physics went non-finite; that env is frozen with reward 0
    steps: jax.Array  # (B,) int32, env steps since reset
    info: dict  # the suite's per-step diagnostics, (B,) float32 each
    task_vars: dict  # per-episode task variables drawn at reset (MetaWorld's target_pos, ...), (B, ...)
    edits: Any = None  # per-env model edits made at reset (MetaWorld's ModelEdits), or None


class Env(abc.ABC):
    """The base of every batched env (MetaWorldEnv, DmcEnv, PointMassEnv, the wrappers): a suite
    writes :meth:`reset_one`, :meth:`step_one` and :meth:`render` for a single env and sets
    ``name``, ``obs_dim``, ``action_dim``, ``max_path_length`` before ``super().__init__()``;
    :meth:`reset` and :meth:`step` are their vmapped, jitted batch (``step`` also runs inside a
    caller's jit / scan, where its jit is inlined)."""

    name: str
    obs_dim: int
    action_dim: int
    max_path_length: int  # env steps an episode may last

    def __init__(self):
        self.reset = jax.jit(self._reset, static_argnums=1)  # (key, n_envs) -> State (B = n_envs)
        self.step = jax.jit(self._step)  # (State, action (B, A)) -> State

    @abc.abstractmethod
    def reset_one(self, key: jax.Array) -> State:
        """One env's initial state (leaves without the env axis)."""

    @abc.abstractmethod
    def step_one(self, state: State, action: jax.Array) -> State:
        """One env's step with ``action`` (A,)."""

    @abc.abstractmethod
    def render(self, state: State, config=None) -> np.ndarray:
        """uint8 (B, H, W, 3) frames of a batched state."""

    def _reset(self, key, n_envs: int) -> State:
        if jax.config.jax_enable_x64:
            from a2a_jax.errors import UserError

            raise UserError(f"{self.name}: envs run in float32; call reset outside jax.enable_x64(True) "
                            "(or unset JAX_ENABLE_X64)")
        return jax.vmap(self.reset_one)(jax.random.split(key, n_envs))

    def _step(self, state: State, action) -> State:
        action = jnp.asarray(action, jnp.float32)
        expected = state.obs.shape[:-1] + (self.action_dim,)
        if action.shape != expected:
            raise ValueError(f"{self.name}: action must have shape {expected} (n_envs, {self.action_dim}), "
                             f"got {action.shape}")
        return jax.vmap(self.step_one)(state, action)

    def default_render_config(self):
        """The view ``render`` shows without a config (ports.render.RenderConfig's defaults)."""
        from ports.render import RenderConfig

        return RenderConfig()


BACKENDS = ("mujoco", "mjx")


@dataclasses.dataclass(frozen=True)
class BackendConfig:
    """Which engine steps an env's physics (MetaWorld, DMC; the point mass is MJX only).

    ``mujoco`` (the default, on every device): C MuJoCo on the host, the reference's own model;
    ``mjx``: MJX on the JAX device. MJX compiles one program per task and env count (on an H200
    61-98 s for MetaWorld, on a 2-core CPU ~2.5 min) and overtakes C MuJoCo only at thousands of
    envs (H200, drawer-open, 4,096 envs: 68,893 env steps/s; C MuJoCo on that host's CPU: 3,665 per
    process at 1 env), a batch none of the paper's protocols steps (docs/envs.md)."""

    backend: str = setting("mujoco", choices=BACKENDS)  # "mujoco" (C MuJoCo on the host) or "mjx" (MJX on the JAX device)
    threads: int = setting(0, min=0)  # mujoco: host threads stepping the envs (0: one per core)


def check_backend(name: str) -> None:
    """Refuses, in one line naming the valid ones, a ``name`` that is not a physics backend."""
    from a2a_jax.errors import UserError

    if name not in BACKENDS:
        raise UserError(f"physics.backend {name!r} is not one of {', '.join(BACKENDS)}; set physics.backend=mujoco "
                        "(C MuJoCo on the host) or mjx (MJX on the JAX device)")


def finite(data) -> jax.Array:
    """True where ``data.qpos`` and ``data.qvel`` are all finite (single env)."""
    return jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))


def freeze(nonfinite, new, old):
    """``old`` where ``nonfinite``, else ``new``, leaf by leaf (single env)."""
    return jax.tree_util.tree_map(lambda n, o: jnp.where(nonfinite, o, n), new, old)


def first_env(state: State, n: int = 1) -> State:
    """The first ``n`` envs of a batched state (for rendering a few rollouts)."""
    return jax.tree.map(lambda x: x[:n] if hasattr(x, "shape") and x.ndim > 0 else x, state)
