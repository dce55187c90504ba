"""Video-TADPoLe rewards (Luo et al. 2024; paper appendix "Video-TADPoLe Reward Computation"),
batched over envs and context windows, for any adaptation mode of :mod:`a2a_jax.composition`.

For a context window of ``n`` achieved frames ``o`` (SD latents, (n, h, w, 4)), source noise
``ε₀ ~ N(0, I)`` and the episode's noise level ``t``, one denoising call on ``õ = add_noise(o, ε₀, t)``
gives ``ε(õ|text)`` and ``ε(õ)``; per frame f (mean over h, w, channels, as the official code
reduces ``‖·‖²`` — the scales w₁ = w₂ = 1,000 are set for that)::

    align[f] = ‖ε(õ|text) − ε(õ)‖²[f]
    rec[f]   = ‖ε(õ) − ε₀‖²[f] − ‖ε(õ|text) − ε₀‖²[f]
    score[f] = symlog(w₁ align[f]) + symlog(w₂ rec[f])

The reward of step j (whose action produced frame ``o_{j+1}``; ``o_0`` is the reset frame) is
the mean of ``score`` at ``o_{j+1}`` over every evaluated window containing it, plus
``sparse_scale · success_j``. Windows (official strided schedule): a window ends at step e —
frames ``o_{e-n+2} … o_{e+1}`` — for e = n−2, n−2+s, n−2+2s, … and at the last step; the first
window's frame ``o_0`` scores no step. The noise level is drawn once per episode (per env)
uniformly in ``[noise_level, noise_level + noise_range)`` (official: ``randint(level, level+100)``;
MetaWorld 700, DMC per method: paper table, :func:`paper_noise_level`), fresh ε₀ per window.

Composition: ε(·|text) and ε(·) are the composed model's conditional and unconditional scores,
i.e. the paper's ε̃ at guidance α = 1 and α = 0 — (L_c, L_u) for vanilla/finetune/dreambooth,
(S_c, S_u) for indomain, (S_c + γ L_c, S_u) for pa, (L_c + γ S_c, L_u) for ipa (the official
reward code's ``adapted_noise_pred_text`` and unconditional branch). The in-domain model is
conditioned on the clean latent of the frame before the window (official ``avdc_cond``).

Devices: with a ``mesh`` (:mod:`a2a_jax.parallel`) the B episodes are split over its devices and
each device scores its own episodes' windows, ``windows_per_call`` per device per model call
(a JAX model jitted over the split batch; a torch model as one replica per device,
:func:`a2a_jax.composition.sharded_score_model`, whose ``make_cond`` gives each replica its cond).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh

from a2a_jax import rng
from a2a_jax.composition import CompositionConfig, EpsPairFn, ScoreModel, _check_pair, _models_for, compose, eps_pairs
from a2a_jax.config import setting
from a2a_jax.diffusion.sampling import add_noise
from a2a_jax.diffusion.schedule import NoiseSchedule
from a2a_jax.envs.names import parse_task
from a2a_jax.parallel import check_divisible, shard_batch


@dataclasses.dataclass(frozen=True)
class TadpoleConfig:
    """Official defaults (cfgs/default.yaml): context 8, stride 4, level 700 (+U[0, 100)), scales 1,000."""

    context_window: int = setting(8, min=1)  # frames per scored window
    stride: int = setting(4, min=1)  # frames between window starts
    noise_level: int | None = setting(None, min=0)  # None: the paper's level for the task and mode (paper_noise_level)
    noise_range: int = setting(100, min=0)  # level drawn from [noise_level, noise_level + noise_range) per episode
    alignment_scale: float = setting(1000.0, min=0)  # scale inside symlog of the text-alignment term
    recon_scale: float = setting(1000.0, min=0)  # scale inside symlog of the reconstruction term
    sparse_scale: float = setting(1.0, min=0)  # MetaWorld success bonus; 0 for DMC (no success signal)
    windows_per_call: int = setting(8, min=1)  # windows per device per model call (memory knob; same results)

    def __post_init__(self):
        if self.context_window < 2 or self.stride < 1 or self.noise_range < 1 or self.windows_per_call < 1:
            raise ValueError(f"need context_window >= 2, stride >= 1, noise_range >= 1, windows_per_call >= 1; got {self}")


# Paper table "VideoTADPoLe Noise Levels for DeepMind Control"; MetaWorld uses 700 for every mode
# (paper: "noise level of 700"), as does any mode the table leaves out (official default).
DMC_NOISE_LEVELS = {
    "humanoid-walk": {"indomain": 600, "finetune": 700, "dreambooth": 500, "pa": 700, "ipa": 600},
    "dog-walk": {"indomain": 600, "finetune": 700, "dreambooth": 600, "pa": 700, "ipa": 500},
}
DEFAULT_NOISE_LEVEL = 700


def paper_noise_level(task: str, mode: str) -> int:
    """The noise level the paper uses for ``task`` (``door-open``, ``dmc-dog-walk``, ...) and ``mode``."""
    return DMC_NOISE_LEVELS.get(parse_task(task).task, {}).get(mode, DEFAULT_NOISE_LEVEL)


def resolve_noise_level(cfg: TadpoleConfig, task: str, mode: str) -> TadpoleConfig:
    """``cfg`` with ``noise_level`` set (the paper's when None)."""
    if cfg.noise_level is not None:
        return cfg
    return dataclasses.replace(cfg, noise_level=paper_noise_level(task, mode))


def symlog(x):
    return jnp.sign(x) * jnp.log1p(jnp.abs(x))


# ------------------------------------------------------------------------------- windows


def window_ends(length: int, context: int, stride: int) -> np.ndarray:
    """Steps e (0-based) at which a window is scored, for an episode of ``length`` steps."""
    if length < context - 1:
        raise ValueError(f"episode of {length} steps is shorter than context_window - 1 = {context - 1}")
    ends = list(range(context - 2, length, stride))
    if ends[-1] != length - 1:
        ends.append(length - 1)
    return np.asarray(ends, np.int32)


def window_frame_index(ends: np.ndarray, context: int) -> np.ndarray:
    """(W, n) frame indices (into o_0 … o_L) of each window."""
    return ends[:, None] - context + 2 + np.arange(context)[None, :]


def step_weights(length: int, context: int, stride: int) -> np.ndarray:
    """(W, n) weights mapping window scores to step rewards: 1 / (number of windows covering the
    step) where the frame scores a step, 0 for ``o_0``. ``rewards = Σ_w weights[w, k] · score[w, k]``
    accumulated at step ``frame_index[w, k] - 1``."""
    ends = window_ends(length, context, stride)
    steps = window_frame_index(ends, context) - 1
    valid = steps >= 0
    counts = np.zeros(length)
    np.add.at(counts, steps[valid], 1.0)
    return np.where(valid, 1.0 / counts[np.maximum(steps, 0)], 0.0)


def window_scores(pair_fn: EpsPairFn, schedule: NoiseSchedule, windows: jax.Array, noise: jax.Array,
                  t: jax.Array, cond: Any, alignment_scale: float, recon_scale: float) -> jax.Array:
    """``windows``, ``noise`` (M, n, h, w, C); ``t`` (M,) int -> per-frame scores (M, n) float32."""
    noisy = add_noise(schedule, windows, noise, t)
    eps_c, eps_u = (e.astype(jnp.float32) for e in pair_fn(noisy, t, cond))
    per_frame = lambda x: jnp.mean(x, axis=(2, 3, 4))
    align = per_frame((eps_c - eps_u) ** 2)
    rec = per_frame((eps_u - noise) ** 2) - per_frame((eps_c - noise) ** 2)
    return symlog(alignment_scale * align) + symlog(recon_scale * rec)


def episode_noise(cfg: TadpoleConfig, key: jax.Array, n_envs: int, n_windows: int, frame_shape: tuple[int, ...]):
    """Per-env noise levels (B,) in [level, level + range) and per-window source noise (B, W, n, ...)."""
    if cfg.noise_level is None:
        raise ValueError("TadpoleConfig.noise_level is None: resolve it first (resolve_noise_level)")
    k_t, k_eps = jax.random.split(key)
    t = jax.random.randint(k_t, (n_envs,), cfg.noise_level, cfg.noise_level + cfg.noise_range)
    noise = rng.normal(k_eps, (n_envs, n_windows, cfg.context_window) + tuple(frame_shape))
    return t, noise


# ---------------------------------------------------------------------------- reward model


@dataclasses.dataclass(frozen=True, eq=False)
class RewardModel:
    """What the reward needs from a (composed) video model.

    ``pair_fn(x_t (M, n, h, w, 4), t (M,), cond) -> (ε(·|text), ε(·))``; ``make_cond(prev (M, h, w, 4))``
    builds its batched cond from the latent of the frame before each window. ``frames``: the
    window size the model requires (the in-domain model's frame count), None for any.
    """

    pair_fn: EpsPairFn
    schedule: NoiseSchedule
    jittable: bool
    make_cond: Callable[[jax.Array], Any]
    frames: int | None = None


def _tile(tree: Any, m: int) -> Any:
    """Repeats a batch-1 cond pytree to batch m."""
    return jax.tree.map(lambda x: jnp.broadcast_to(x, (m,) + x.shape[1:]), tree)


def composed_reward_model(cfg: CompositionConfig, small: ScoreModel | None, large: ScoreModel | None, *,
                          small_text: jax.Array | None = None,
                          large_cond: Callable[[int], Any] | None = None) -> RewardModel:
    """The reward's (ε(·|text), ε(·)) for an adaptation mode: the composition at guidance 1 and 0.

    ``small_text`` (1, L, D): the in-domain prompt's text embedding; ``large_cond(m)``: the large
    model's cond for a batch of m videos (e.g. ``ports.animatediff.animatediff_cond`` of the prompt).
    """
    small, large = _models_for(cfg, small, large)
    if small is not None and large is not None:
        _check_pair(small, large)
    if small is not None and small_text is None:
        raise ValueError(f"composition mode {cfg.mode!r} uses the in-domain model: pass small_text (1, L, D)")
    if large is not None and large_cond is None:
        raise ValueError(f"composition mode {cfg.mode!r} uses the large model: pass large_cond(batch) -> cond")
    cond_cfg = dataclasses.replace(cfg, guidance=1.0)
    uncond_cfg = dataclasses.replace(cfg, guidance=0.0)

    def pair_fn(x_t, t, cond):
        pairs = eps_pairs(cfg, small, large, x_t, x_t, t, cond)
        return compose(cond_cfg, *pairs), compose(uncond_cfg, *pairs)

    def make_cond(prev):
        cond = {}
        if small is not None:
            cond["small"] = {"frame": prev, "text": _tile(small_text, prev.shape[0])}
        if large is not None:
            cond["large"] = large_cond(prev.shape[0])
        return cond

    jittable = all(m.jittable for m in (small, large) if m is not None)
    schedule = (small or large).schedule
    return RewardModel(pair_fn, schedule, jittable, make_cond, frames=small.num_frames if small is not None else None)


# ------------------------------------------------------------------------------- rewards


def tadpole_rewards(model: RewardModel, cfg: TadpoleConfig, latents: jax.Array, success: jax.Array,
                    t: jax.Array, noise: jax.Array, mesh: Mesh | None = None) -> jax.Array:
    """Step rewards (B, L) of B episodes.

    ``latents`` (B, L+1, h, w, C): o_0 (reset frame) … o_L; ``success`` (B, L) (after each step);
    ``t`` (B,) the episodes' noise levels; ``noise`` (B, W, n, h, w, C) the windows' ε₀
    (:func:`episode_noise`). Windows are scored ``windows_per_call`` at a time on each device of
    ``mesh`` (None: where the inputs are), the episodes split over it (B a multiple of its size).
    """
    n, s = cfg.context_window, cfg.stride
    if model.frames is not None and model.frames != n:
        raise ValueError(f"context_window {n} does not match the in-domain model's {model.frames} frames")
    b, frames_plus_one = latents.shape[:2]
    length = frames_plus_one - 1
    ends = window_ends(length, n, s)
    idx = window_frame_index(ends, n)  # (W, n)
    w = len(ends)
    if noise.shape[:3] != (b, w, n) or success.shape != (b, length) or t.shape != (b,):
        raise ValueError(f"for {b} episodes of {length} steps with {w} windows of {n}: need noise (B, W, n, ...), "
                         f"success (B, L), t (B,); got {noise.shape}, {success.shape}, {t.shape}")
    if mesh is not None:
        check_divisible(b, mesh, "episodes")
        latents, success, t, noise = shard_batch((latents, success, t, noise), mesh)
    devices = 1 if mesh is None else mesh.devices.size
    # (devices, windows of that device's episodes, ...): episode-major, so each device's rows are its own
    windows = latents[:, idx].reshape((devices, b // devices * w, n) + latents.shape[2:])
    prev = latents[:, np.maximum(ends - n + 1, 0)].reshape(windows.shape[:2] + latents.shape[2:])
    per_device = (noise.reshape(windows.shape), jnp.repeat(t, w).reshape(windows.shape[:2]))
    score = _score_chunks(model, cfg, windows, prev, *per_device).reshape(b, w, n)
    weights = jnp.asarray(step_weights(length, n, s), jnp.float32)
    steps = jnp.asarray(np.maximum(idx - 1, 0))
    rewards = jnp.zeros((b, length)).at[:, steps].add(score * weights)
    return rewards + cfg.sparse_scale * success.astype(jnp.float32)


def _score_chunks(model, cfg, windows, prev, noise, t):
    """Inputs (devices, m, ...): ``windows_per_call`` rows of every device per model call -> (devices, m, n)."""
    d, m, k = windows.shape[0], windows.shape[1], cfg.windows_per_call
    pad = (-m) % k
    padded = [jnp.concatenate([a, jnp.repeat(a[:, -1:], pad, 1)], 1) if pad else a for a in (windows, prev, noise, t)]
    fn = _chunk_fn(model.pair_fn, model.jittable, cfg.alignment_scale, cfg.recon_scale)
    flat = lambda a: a.reshape((d * a.shape[1],) + a.shape[2:])
    chunks = []
    for i in range(0, m + pad, k):
        w, p, n, tt = (flat(a[:, i:i + k]) for a in padded)
        chunks.append(fn(model.schedule, w, model.make_cond(p), n, tt))
    return jnp.concatenate([c.reshape((d, -1) + c.shape[1:]) for c in chunks], 1)[:, :m]


@functools.cache
def _chunk_fn(pair_fn: EpsPairFn, jittable: bool, alignment_scale: float, recon_scale: float):
    """The window scorer of one composed ``pair_fn``, its cond an argument: reward models that
    differ only in ``make_cond`` (one per task of a method) share one compile."""
    def fn(schedule, windows, cond, noise, t):
        return window_scores(pair_fn, schedule, windows, noise, t, cond, alignment_scale, recon_scale)

    return jax.jit(fn) if jittable else fn


def episode_rewards(model: RewardModel, cfg: TadpoleConfig, latents: jax.Array, success: jax.Array,
                    key: jax.Array, mesh: Mesh | None = None) -> jax.Array:
    """:func:`tadpole_rewards` with the episode noise drawn from ``key``."""
    b, length = success.shape
    n_windows = len(window_ends(length, cfg.context_window, cfg.stride))
    t, noise = episode_noise(cfg, key, b, n_windows, latents.shape[2:])
    return tadpole_rewards(model, cfg, latents, success, t, noise, mesh)
