"""TD-MPC (Hansen et al., 2022; v1, as the paper uses it) in JAX: MPPI/CEM planning in the latent
space of its TOLD model (:mod:`a2a_jax.models.told`), prioritized replay, and the TD update, all
pure and jitted.

Shapes: observations (B, obs_dim) float32, actions (B, action_dim) in [-1, 1]. Planning is
written for one env and vmapped over the N envs of the batched MJX env API; an update is one
gradient step on a batch of ``batch_size`` sub-trajectories of ``horizon + 1`` steps.

Devices (:mod:`a2a_jax.parallel`): planning runs jitted on envs split over a mesh (pass
batch-sharded ``obs`` / ``prev_mean`` and replicated params); ``update(..., mesh=)`` splits each
sampled batch over the mesh with the agent and replay replicated, so XLA averages the gradients
across devices (an all-reduce) and every device applies the same step.

Defaults are the paper's hyperparameter table (= the official TD-MPC config): horizon 5, 512
samples, 64 elites, 5% policy trajectories, momentum 0.1, temperature 0.5, min std 0.05,
discount 0.99, PER α 0.6 / β 0.4, λ (rho) 0.5, loss coefficients reward 0.5 / value 0.1 /
consistency 2, Adam, gradient clip 10, target EMA τ 0.01 every 2 updates, std schedule
0.5 → 0.05 and horizon schedule 1 → 5 over 25k steps, 5k seed steps. Per domain (configs/):
iterations 6 / latent 50 / lr 1e-3 / batch 512 (MetaWorld), 12 / 100 / 1e-3 / 512 (humanoid),
8 / 100 / 3e-4 / 2048 (dog).

Semantics follow the official implementation (read, not copied): the TD target uses the
online encoder and policy with the target Q ensemble; the policy loss is the λ-discounted
−min(Q1, Q2) over the latent rollout (Q parameters frozen); priorities are the λ-discounted
L1 TD errors; the last ``horizon`` steps of each episode get priority 0 so a sampled
sub-trajectory never crosses an episode end; importance weights ``(size·p)^−β / max``.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct
from jax.sharding import Mesh

from a2a_jax.config import ConfigError, setting
from a2a_jax.models.told import TOLD
from a2a_jax.parallel import check_divisible, constrain_batch


@dataclasses.dataclass(frozen=True)
class TDMPCConfig:
    # planning
    iterations: int = setting(6, min=1)  # MPPI planning iterations
    num_samples: int = setting(512, min=1)  # action sequences sampled per iteration
    num_elites: int = setting(64, min=1)  # best sequences refitting the sampling distribution
    mixture_coef: float = setting(0.05, min=0, max=1)  # fraction of num_samples drawn from the policy
    min_std: float = setting(0.05, min=0)  # smallest sampling std
    temperature: float = setting(0.5, min=0)  # MPPI softmax temperature
    momentum: float = setting(0.1, min=0, max=1)  # momentum of the sampling mean
    horizon: int = setting(5, min=1)  # planning horizon (agent steps)
    # learning
    discount: float = setting(0.99, min=0, max=1)  # reward discount
    batch_size: int = setting(512, min=1)  # replay samples per update
    reward_coef: float = setting(0.5, min=0)  # reward loss weight
    value_coef: float = setting(0.1, min=0)  # value loss weight
    consistency_coef: float = setting(2.0, min=0)  # latent consistency loss weight
    rho: float = setting(0.5, min=0, max=1)  # per-step loss decay over the horizon
    lr: float = setting(1e-3, min=0)  # Adam learning rate
    std_init: float = setting(0.5, min=0)  # std_schedule linear(std_init, min_std, schedule_steps)
    horizon_init: int = setting(1, min=1)  # horizon_schedule linear(horizon_init, horizon, schedule_steps)
    schedule_steps: int = setting(25000, min=1)  # agent steps of the std / horizon schedules
    per_alpha: float = setting(0.6, min=0)  # prioritized replay exponent
    per_beta: float = setting(0.4, min=0)  # prioritized replay importance-sampling exponent
    per_eps: float = setting(1e-6, min=0)  # priority floor
    grad_clip_norm: float = setting(10.0, min=0)  # gradient-norm clip
    seed_steps: int = setting(5000, min=0)  # random-action agent steps before training
    update_freq: int = setting(2, min=1)  # agent steps per update
    tau: float = setting(0.01, min=0, max=1)  # target network Polyak rate
    # architecture
    enc_dim: int = setting(256, min=1)  # encoder hidden width
    mlp_dim: int = setting(512, min=1)  # MLP hidden width
    latent_dim: int = setting(50, min=1)  # latent state size

    def __post_init__(self):
        if self.num_elites > self.num_samples + self.num_pi_trajs:
            raise ConfigError(f"num_elites {self.num_elites} exceeds the {self.num_samples + self.num_pi_trajs} samples (lower tdmpc.num_elites)")
        if not 1 <= self.horizon_init <= self.horizon:
            raise ConfigError(f"need 1 <= tdmpc.horizon_init <= tdmpc.horizon, got {self.horizon_init}, {self.horizon}")

    @property
    def num_pi_trajs(self) -> int:
        return int(self.mixture_coef * self.num_samples)


def linear_schedule(init: float, final: float, duration: int, step) -> Any:
    mix = jnp.clip(jnp.asarray(step, jnp.float32) / duration, 0.0, 1.0)
    return (1.0 - mix) * init + mix * final


def planning_horizon(cfg: TDMPCConfig, step: int) -> int:
    """The horizon schedule at agent step ``step`` (a Python int: the horizon is a static shape)."""
    mix = min(max(step / cfg.schedule_steps, 0.0), 1.0)
    return int(min(cfg.horizon, (1.0 - mix) * cfg.horizon_init + mix * cfg.horizon))


def planning_std(cfg: TDMPCConfig, step) -> jax.Array:
    """The lower bound on the CEM std at ``step`` (the std schedule)."""
    return linear_schedule(cfg.std_init, cfg.min_std, cfg.schedule_steps, step)


# ---------------------------------------------------------------------------- agent state


@struct.dataclass
class AgentState:
    params: dict
    target_params: dict
    opt_state: Any  # Adam over every module but the policy
    pi_opt_state: Any  # Adam over the policy
    updates: jax.Array  # int32 (): gradient updates applied


def _split_pi(params: dict) -> tuple[dict, dict]:
    return {k: v for k, v in params.items() if k != "pi"}, params["pi"]


def _optimizer(cfg: TDMPCConfig) -> optax.GradientTransformation:
    return optax.chain(optax.clip_by_global_norm(cfg.grad_clip_norm), optax.adam(cfg.lr, b1=0.9, b2=0.999))


def init_agent(told: TOLD, key: jax.Array) -> AgentState:
    params = told.init(key)
    model, pi = _split_pi(params)
    opt = _optimizer(told.cfg)
    target = jax.tree.map(jnp.copy, params)  # own buffers: update() donates both
    return AgentState(params, target, opt.init(model), opt.init(pi), jnp.zeros((), jnp.int32))


# ------------------------------------------------------------------------------------ replay


@struct.dataclass
class Replay:
    """Flat transition storage, episodes written contiguously. Row i: ``obs[i]`` -(``action[i]``)->
    ``next_obs[i]`` with ``reward[i]``; ``priority`` 0 marks unfilled rows and episode tails."""

    obs: jax.Array  # (C, obs_dim)
    next_obs: jax.Array  # (C, obs_dim)
    action: jax.Array  # (C, A)
    reward: jax.Array  # (C,)
    priority: jax.Array  # (C,)
    size: jax.Array  # int32 ()


def init_replay(capacity: int, obs_dim: int, action_dim: int) -> Replay:
    z = functools.partial(jnp.zeros, dtype=jnp.float32)
    return Replay(z((capacity, obs_dim)), z((capacity, obs_dim)), z((capacity, action_dim)), z((capacity,)),
                  z((capacity,)), jnp.zeros((), jnp.int32))


@functools.partial(jax.jit, static_argnames=("horizon",), donate_argnums=0)
def add_episodes(replay: Replay, obs: jax.Array, action: jax.Array, reward: jax.Array, *, horizon: int) -> Replay:
    """Appends N episodes: ``obs`` (N, L+1, D) (reset observation first), ``action`` (N, L, A),
    ``reward`` (N, L). New rows get the current maximum priority (1 in an empty buffer), except
    each episode's last ``horizon`` rows (0). The caller checks the capacity (:func:`check_capacity`)."""
    n, length = reward.shape
    filled = jnp.arange(replay.priority.shape[0]) < replay.size
    max_priority = jnp.where(replay.size == 0, 1.0, jnp.max(jnp.where(filled, replay.priority, 0.0)))
    prio = jnp.where(jnp.arange(length) >= length - horizon, 0.0, max_priority)
    rows = {
        "obs": obs[:, :-1].reshape(n * length, -1), "next_obs": obs[:, 1:].reshape(n * length, -1),
        "action": action.reshape(n * length, -1), "reward": reward.reshape(-1),
        "priority": jnp.broadcast_to(prio, (n, length)).reshape(-1),
    }
    at = replay.size
    new = {k: jax.lax.dynamic_update_slice_in_dim(getattr(replay, k), v.astype(jnp.float32), at, 0)
           for k, v in rows.items()}
    return replay.replace(**new, size=replay.size + n * length)


def check_capacity(replay: Replay, n_new: int) -> None:
    capacity, size = replay.priority.shape[0], int(replay.size)
    if size + n_new > capacity:
        raise ConfigError(f"replay buffer full: {size} + {n_new} rows exceed its capacity {capacity} (raise max_buffer_size)")


def sample_batch(cfg: TDMPCConfig, replay: Replay, key: jax.Array):
    """PER without replacement (Gumbel top-k over ``priority^α``). Returns ``idx`` (B,), ``weights``
    (B,), and ``obs`` (B, D), ``next_obs`` (H+1, B, D), ``action`` (H+1, B, A), ``reward`` (H+1, B)."""
    logp = jnp.where(replay.priority > 0, cfg.per_alpha * jnp.log(jnp.maximum(replay.priority, 1e-30)), -jnp.inf)
    gumbel = jax.random.gumbel(key, logp.shape)
    _, idx = jax.lax.top_k(logp + gumbel, cfg.batch_size)
    p = jnp.exp(logp - jax.nn.logsumexp(logp))
    weights = (replay.size * p[idx]) ** (-cfg.per_beta)
    weights = weights / jnp.max(weights)
    steps = idx[None, :] + jnp.arange(cfg.horizon + 1)[:, None]  # (H+1, B)
    return idx, weights, replay.obs[idx], replay.next_obs[steps], replay.action[steps], replay.reward[steps]


# ------------------------------------------------------------------------------------ update


def _update(told: TOLD, agent: AgentState, replay: Replay, key: jax.Array,
            mesh: Mesh | None = None) -> tuple[AgentState, Replay, dict]:
    cfg = told.cfg
    k_sample, k_td, k_pi = jax.random.split(key, 3)
    idx, weights, obs, next_obs, action, reward = sample_batch(cfg, replay, k_sample)
    weights, obs = constrain_batch((weights, obs), mesh)  # data parallel: batch axis over the mesh
    next_obs, action, reward = constrain_batch((next_obs, action, reward), mesh, axis=1)
    horizon = cfg.horizon
    rho = cfg.rho ** jnp.arange(horizon, dtype=jnp.float32)
    params, target = agent.params, agent.target_params

    # TD targets (no gradient): online encoder + noisy online policy, target Q ensemble.
    next_z = told.encode(params, next_obs[:horizon])  # (H, B, latent)
    pi_next = told.pi(params, next_z, cfg.min_std, k_td)
    td_target = reward[:horizon] + cfg.discount * jnp.minimum(*told.q(target, next_z, pi_next))
    target_z = told.encode(target, next_obs[:horizon])

    def model_loss(model_params):
        p = {**model_params, "pi": params["pi"]}

        def rollout(z, inputs):
            a, = inputs
            q1, q2 = told.q(p, z, a)
            z_next, r = told.next(p, z, a)
            return z_next, (z_next, r, q1, q2)

        z0 = told.encode(p, obs)
        _, (zs, r_pred, q1, q2) = jax.lax.scan(rollout, z0, (action[:horizon],))
        consistency = jnp.einsum("t,tb->b", rho, jnp.mean((zs - target_z) ** 2, -1))
        reward_loss = jnp.einsum("t,tb->b", rho, (r_pred - reward[:horizon]) ** 2)
        value = jnp.einsum("t,tb->b", rho, (q1 - td_target) ** 2 + (q2 - td_target) ** 2)
        priority = jnp.einsum("t,tb->b", rho, jnp.abs(q1 - td_target) + jnp.abs(q2 - td_target))
        total = (cfg.consistency_coef * jnp.minimum(consistency, 1e4) + cfg.reward_coef * jnp.minimum(reward_loss, 1e4)
                 + cfg.value_coef * jnp.minimum(value, 1e4))
        weighted = jnp.mean(total * weights)
        latents = jax.lax.stop_gradient(jnp.concatenate([z0[None], zs]))  # (H+1, B, latent)
        aux = {"consistency_loss": consistency.mean(), "reward_loss": reward_loss.mean(), "value_loss": value.mean(),
               "total_loss": total.mean(), "weighted_loss": weighted, "priority": jax.lax.stop_gradient(priority),
               "latents": latents}
        return weighted / horizon, aux  # the official gradient hook scales by 1/horizon

    model_params, pi_params = _split_pi(params)
    grads, aux = jax.grad(model_loss, has_aux=True)(model_params)
    opt = _optimizer(cfg)
    updates, opt_state = opt.update(grads, agent.opt_state, model_params)
    model_params = optax.apply_updates(model_params, updates)
    grad_norm = optax.tree.norm(grads)

    rho_pi = cfg.rho ** jnp.arange(horizon + 1, dtype=jnp.float32)
    latents = aux.pop("latents")

    def pi_loss(pi_p):
        p = {**model_params, "pi": pi_p}
        a = told.pi(p, latents, cfg.min_std, k_pi)
        q = jnp.minimum(*told.q(p, latents, a))  # (H+1, B)
        return -jnp.sum(rho_pi * q.mean(-1))

    loss_pi, pi_grads = jax.value_and_grad(pi_loss)(pi_params)
    pi_updates, pi_opt_state = opt.update(pi_grads, agent.pi_opt_state, pi_params)
    pi_params = optax.apply_updates(pi_params, pi_updates)
    new_params = {**model_params, "pi": pi_params}
    target = jax.lax.cond(
        agent.updates % cfg.update_freq == 0,
        lambda t: jax.tree.map(lambda old, new: old + cfg.tau * (new - old), t, new_params),
        lambda t: t, target)
    priority = jnp.minimum(aux.pop("priority"), 1e4) + cfg.per_eps
    replay = replay.replace(priority=replay.priority.at[idx].set(priority))
    metrics = {**aux, "pi_loss": loss_pi, "grad_norm": grad_norm}
    return AgentState(new_params, target, opt_state, pi_opt_state, agent.updates + 1), replay, metrics


@functools.partial(jax.jit, static_argnames=("told", "num_updates", "mesh"), donate_argnums=(1, 2))
def update(told: TOLD, agent: AgentState, replay: Replay, key: jax.Array, *, num_updates: int,
           mesh: Mesh | None = None):
    """``num_updates`` consecutive TD-MPC updates (one ``lax.scan``); update u draws its batch and
    noise from ``fold_in(key, u)``. With ``mesh`` (agent and replay replicated on it) each batch is
    split over its devices (``batch_size`` a multiple of their count). Returns (agent, replay,
    metrics of the last update)."""
    if mesh is not None:
        check_divisible(told.cfg.batch_size, mesh, "tdmpc.batch_size")

    def body(carry, u):
        a, r = carry
        a, r, m = _update(told, a, r, jax.random.fold_in(key, u), mesh)
        return (a, r), m

    (agent, replay), metrics = jax.lax.scan(body, (agent, replay), jnp.arange(num_updates))
    return agent, replay, jax.tree.map(lambda m: m[-1], metrics)


# ---------------------------------------------------------------------------------- planning


def estimate_value(told: TOLD, params, z, actions, key):
    """Σ_t γ^t r_t + γ^h min(Q1, Q2)(z_h, π(z_h)) for ``actions`` (h, S, A) from latents ``z`` (S, latent)."""
    cfg = told.cfg

    def body(carry, a):
        z, g, disc = carry
        z, r = told.next(params, z, a)
        return (z, g + disc * r, disc * cfg.discount), None

    (z, g, disc), _ = jax.lax.scan(body, (z, jnp.zeros(z.shape[0]), jnp.float32(1.0)), actions)
    return g + disc * jnp.minimum(*told.q(params, z, told.pi(params, z, cfg.min_std, key)))


def plan_one(told: TOLD, params, obs, prev_mean, t0, std_floor, key, *, horizon: int, eval_mode: bool):
    """CEM/MPPI in latent space for one env. ``obs`` (D,), ``prev_mean`` (H_max, A) (the last
    plan's mean, shifted in unless ``t0``). Returns (action (A,), new mean (H_max, A))."""
    cfg = told.cfg
    adim = told.action_dim
    k_pi, k_iter, k_pick, k_noise = jax.random.split(key, 4)
    z = told.encode(params, obs)
    n_pi = cfg.num_pi_trajs

    def pi_step(z, k):
        a = told.pi(params, z, cfg.min_std, k)
        return told.next(params, z, a)[0], a

    _, pi_actions = jax.lax.scan(pi_step, jnp.broadcast_to(z, (n_pi, z.shape[-1])), jax.random.split(k_pi, horizon))

    shifted = jnp.concatenate([prev_mean[1:horizon], jnp.zeros((1, adim))])
    mean = jnp.where(t0, jnp.zeros((horizon, adim)), shifted)
    std = jnp.full((horizon, adim), 2.0)
    z_all = jnp.broadcast_to(z, (cfg.num_samples + n_pi, z.shape[-1]))

    def iteration(carry, k):
        mean, std, _, _, _ = carry
        k_a, k_v = jax.random.split(k)
        noise = jax.random.normal(k_a, (horizon, cfg.num_samples, adim))
        actions = jnp.clip(mean[:, None] + std[:, None] * noise, -1.0, 1.0)
        actions = jnp.concatenate([actions, pi_actions], 1)
        value = jnp.nan_to_num(estimate_value(told, params, z_all, actions, k_v), nan=0.0)
        elite_value, elite_idx = jax.lax.top_k(value, cfg.num_elites)
        elite_actions = actions[:, elite_idx]  # (h, E, A)
        score = jnp.exp(cfg.temperature * (elite_value - elite_value.max()))
        score = score / score.sum()
        new_mean = jnp.einsum("e,hea->ha", score, elite_actions) / (score.sum() + 1e-9)
        new_std = jnp.sqrt(jnp.einsum("e,hea->ha", score, (elite_actions - new_mean[:, None]) ** 2) / (score.sum() + 1e-9))
        new_std = jnp.clip(new_std, std_floor, 2.0)
        mean = cfg.momentum * mean + (1.0 - cfg.momentum) * new_mean
        return (mean, new_std, score, elite_actions, new_std), None

    init = (mean, std, jnp.zeros(cfg.num_elites), jnp.zeros((horizon, cfg.num_elites, adim)), std)
    (mean, _, score, elite_actions, last_std), _ = jax.lax.scan(iteration, init, jax.random.split(k_iter, cfg.iterations))
    pick = jax.random.choice(k_pick, cfg.num_elites, p=score)
    action = elite_actions[0, pick]
    if not eval_mode:
        action = action + last_std[0] * jax.random.normal(k_noise, (adim,))
    full_mean = jnp.zeros_like(prev_mean).at[:horizon].set(mean)
    return action, full_mean


@functools.partial(jax.jit, static_argnames=("told", "horizon", "eval_mode"))
def plan(told: TOLD, params, obs, prev_mean, t0, step, key, *, horizon: int, eval_mode: bool):
    """Batched planning: ``obs`` (N, D), ``prev_mean`` (N, H_max, A), ``t0`` bool () -> actions
    (N, A), means (N, H_max, A). Env i uses ``fold_in(key, i)``."""
    keys = jax.vmap(lambda i: jax.random.fold_in(key, i))(jnp.arange(obs.shape[0]))
    std_floor = planning_std(told.cfg, step)
    fn = functools.partial(plan_one, told, params, horizon=horizon, eval_mode=eval_mode)
    return jax.vmap(fn, in_axes=(0, 0, None, None, 0))(obs, prev_mean, t0, std_floor, keys)
