"""TD-MPC's Task-Oriented Latent Dynamics model (TOLD; Hansen et al., 2022, v1): encoder, latent
dynamics, reward, policy and two Q heads as Flax modules, and :class:`TOLD`, pure functions over
their params dict. Shapes: observations (…, obs_dim), latents (…, latent_dim), actions (…, A).
Its planner, replay and update are :mod:`a2a_jax.rl.tdmpc`'s."""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

_orth = nn.initializers.orthogonal()


class MLP(nn.Module):
    """Dense-ELU-Dense-ELU-Dense; ``zero_last`` zero-initialises the output layer."""

    hidden: int
    out: int
    zero_last: bool = False

    @nn.compact
    def __call__(self, x):
        x = nn.elu(nn.Dense(self.hidden, kernel_init=_orth)(x))
        x = nn.elu(nn.Dense(self.hidden, kernel_init=_orth)(x))
        init = nn.initializers.zeros if self.zero_last else _orth
        return nn.Dense(self.out, kernel_init=init)(x)


class Encoder(nn.Module):
    hidden: int
    latent: int

    @nn.compact
    def __call__(self, obs):
        return nn.Dense(self.latent, kernel_init=_orth)(nn.elu(nn.Dense(self.hidden, kernel_init=_orth)(obs)))


class QNet(nn.Module):
    """Dense-LayerNorm-tanh-Dense-ELU-Dense(1), output layer zero-initialised."""

    hidden: int

    @nn.compact
    def __call__(self, x):
        x = jnp.tanh(nn.LayerNorm(epsilon=1e-5)(nn.Dense(self.hidden, kernel_init=_orth)(x)))
        x = nn.elu(nn.Dense(self.hidden, kernel_init=_orth)(x))
        return nn.Dense(1, kernel_init=nn.initializers.zeros)(x)


@dataclasses.dataclass(frozen=True)
class TOLD:
    """Task-Oriented Latent Dynamics: pure functions over a params dict
    ``{"encoder", "dynamics", "reward", "pi", "q1", "q2"}``."""

    cfg: Any  # the agent's TDMPCConfig (a2a_jax.rl.tdmpc): enc_dim, latent_dim, mlp_dim here
    obs_dim: int
    action_dim: int

    def modules(self) -> dict[str, nn.Module]:
        c = self.cfg
        return {
            "encoder": Encoder(c.enc_dim, c.latent_dim),
            "dynamics": MLP(c.mlp_dim, c.latent_dim),
            "reward": MLP(c.mlp_dim, 1, zero_last=True),
            "pi": MLP(c.mlp_dim, self.action_dim),
            "q1": QNet(c.mlp_dim),
            "q2": QNet(c.mlp_dim),
        }

    def init(self, key: jax.Array) -> dict:
        c, mods = self.cfg, self.modules()
        obs = jnp.zeros((1, self.obs_dim))
        za = jnp.zeros((1, c.latent_dim + self.action_dim))
        inputs = {"encoder": obs, "dynamics": za, "reward": za, "pi": jnp.zeros((1, c.latent_dim)), "q1": za, "q2": za}
        keys = dict(zip(mods, jax.random.split(key, len(mods))))
        return {name: m.init(keys[name], inputs[name])["params"] for name, m in mods.items()}

    def _apply(self, params, name, x):
        return self.modules()[name].apply({"params": params[name]}, x)

    def encode(self, params, obs):
        """(…, obs_dim) -> (…, latent_dim)."""
        return self._apply(params, "encoder", obs)

    def next(self, params, z, a):
        """Latent dynamics and reward: (…, latent), (…, A) -> next latent (…, latent), reward (…,)."""
        x = jnp.concatenate([z, a], -1)
        return self._apply(params, "dynamics", x), self._apply(params, "reward", x)[..., 0]

    def pi(self, params, z, std: float = 0.0, key: jax.Array | None = None):
        """tanh policy mean, plus (std > 0) truncated-normal noise clipped at ±0.3, the sample
        clamped into (−1, 1) with a straight-through gradient."""
        mu = jnp.tanh(self._apply(params, "pi", z))
        if std <= 0:
            return mu
        x = mu + jnp.clip(std * jax.random.normal(key, mu.shape), -0.3, 0.3)
        clamped = jnp.clip(x, -1.0 + 1e-6, 1.0 - 1e-6)
        return x - jax.lax.stop_gradient(x) + jax.lax.stop_gradient(clamped)

    def q(self, params, z, a):
        """(Q1, Q2), each (…,)."""
        x = jnp.concatenate([z, a], -1)
        return self._apply(params, "q1", x)[..., 0], self._apply(params, "q2", x)[..., 0]
