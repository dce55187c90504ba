"""Training the inverse dynamics model: ``a2a train-idm [config=NAME] [key=value ...]``.

Data: the (frame_t, frame_t+1, action_t) transitions of a demonstration dataset
(:mod:`a2a_jax.data`; paper: the expert + suboptimal mixture, ``configs/collect_idm.yaml``);
``data.max_gap`` > 1 pairs frame_t with frame_t+g (g uniform in [1, max_gap], each step's gaps
drawn from (seed, step)) and targets the mean action over those g steps.
Paper table: AdamW, lr 3e-5, 20 epochs, MSE on the 4-dim action. Epoch ``e`` visits the
transitions in the order ``default_rng((seed, e)).permutation(N)`` (last partial batch dropped),
so step ``s``'s batch depends on ``s`` alone and a resumed run equals an uninterrupted one.

With the default conv encoder, encoder and head train together on the frames; with the frozen
VC-1 encoder every frame is embedded once up front and only the head trains.

Outputs under ``out_dir`` (locked for the run; :mod:`a2a_jax.run_folder`, :mod:`a2a_jax.checkpoints`, :mod:`a2a_jax.train_loop`):
``config.yaml``, ``checkpoints/<step>`` (orbax, atomic, with its sha256 in ``checksums.json``),
``metrics.csv`` / ``metrics.jsonl`` (step, loss, grad_norm, steps_per_s). ``resume=true``
continues from the newest checkpoint that verifies; a non-finite loss stops the run naming the step.
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from a2a_jax.checkpoints import Checkpoints, LoadedRun, RunKind, resume
from a2a_jax.config import ConfigError, setting
from a2a_jax.models.idm import IDMConfig, InverseDynamics, init_idm, load_frozen_encoder
from a2a_jax.run_folder import output_lock
from a2a_jax.train_loop import Hooks, StepLog, init_key, train_loop


@dataclasses.dataclass(frozen=True)
class IDMDataConfig:
    path: str = "outputs/demos/idm"  # a collected dataset folder (a2a collect)
    tasks: tuple[str, ...] | None = None  # tasks read; None: every task in it
    policies: tuple[str, ...] | None = None  # None: every policy (expert + suboptimal)
    # pairs (t, t + g), g drawn uniformly from [1, max_gap] (cut at the episode's end), target the mean
    # action over those g steps: an IDM for plans whose frames lie several steps apart. 1: consecutive (paper)
    max_gap: int = setting(1, min=1)


@dataclasses.dataclass(frozen=True)
class IDMTrainConfig:
    model: IDMConfig = IDMConfig()
    data: IDMDataConfig = IDMDataConfig()
    epochs: int = setting(20, min=1)  # passes over the frame pairs
    batch_size: int = setting(64, min=1)  # frame pairs per step
    lr: float = setting(3e-5, min=0)  # AdamW learning rate
    weight_decay: float = setting(0.01, min=0)  # AdamW weight decay (torch's default)
    grad_clip: float = setting(1.0, min=0)  # global gradient-norm clip (0: none)
    seed: int = 0  # seeds initialization and the epoch permutations
    out_dir: str = "runs/idm"  # run folder: checkpoints, logs, config.yaml
    resume: bool = False  # continue the run in out_dir from its newest checkpoint
    log_every: int = setting(50, min=1)  # steps between log lines
    ckpt_every: int = setting(1000, min=1)  # steps between checkpoints
    keep_checkpoints: int = setting(2, min=1)  # newest checkpoints kept


# the fields that change what step s computes (the resume rule of a2a_jax.checkpoints)
RESUME_MUST_MATCH = ("model", "data", "batch_size", "lr", "weight_decay", "grad_clip", "seed")


@struct.dataclass
class IDMState:
    step: jax.Array  # int32 (): updates applied
    params: Any  # trainable: {"encoder", "head"} (conv) or {"head"} (frozen encoder)
    opt_state: Any


@dataclasses.dataclass(frozen=True)
class Transitions:
    """``inputs`` (E, T+1, ...) per frame: uint8 frames (E, T+1, H, W, 3), or embeddings
    (E, T+1, D) for a frozen encoder; ``actions`` (E, T, A); ``index`` (N, 2) valid (episode, step)."""

    inputs: np.ndarray
    actions: np.ndarray
    index: np.ndarray

    def batch(self, rows: np.ndarray, gaps: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(inputs at t, inputs at t + g, mean action over [t, t + g))`` of ``rows``; ``gaps`` g (len(rows),),
        cut at each episode's end (None: 1)."""
        e, t = self.index[rows, 0], self.index[rows, 1]
        if gaps is None:
            return self.inputs[e, t], self.inputs[e, t + 1], self.actions[e, t]
        g = np.minimum(gaps, self.lengths[e] - t)
        summed = self.summed_actions
        return self.inputs[e, t], self.inputs[e, t + g], (summed[e, t + g] - summed[e, t]) / g[:, None]

    @functools.cached_property
    def lengths(self) -> np.ndarray:
        """(E,) valid transitions per episode."""
        return np.bincount(self.index[:, 0], minlength=len(self.inputs))

    @functools.cached_property
    def summed_actions(self) -> np.ndarray:
        """(E, T+1, A) running sums of the actions, 0 first: the sum over [t, t + g) is [t + g] − [t]."""
        return np.concatenate([np.zeros_like(self.actions[:, :1]), np.cumsum(self.actions, axis=1)], axis=1)


def transition_index(length: np.ndarray, steps: int) -> np.ndarray:
    """(N, 2) (episode, step) of every valid transition of episodes with ``length`` (E,) steps."""
    return np.stack(np.nonzero(np.arange(steps)[None] < np.asarray(length)[:, None]), axis=1)


def optimizer(cfg: IDMTrainConfig) -> optax.GradientTransformation:
    return _optimizer(cfg.lr, cfg.weight_decay, cfg.grad_clip)


@functools.cache  # one object per setting, so the jitted step (static on it) compiles once per process
def _optimizer(lr: float, weight_decay: float, grad_clip: float) -> optax.GradientTransformation:
    return optax.chain(optax.clip_by_global_norm(grad_clip), optax.adamw(lr, weight_decay=weight_decay))


def embed_all(model: InverseDynamics, encoder_params, frames: np.ndarray, chunk: int = 64) -> np.ndarray:
    """uint8 (E, T+1, H, W, 3) -> float32 (E, T+1, D) embeddings, ``chunk`` frames per call."""
    flat = frames.reshape(-1, *frames.shape[2:])
    embed = jax.jit(lambda p, x: model.apply({"params": {"encoder": p}}, x, method=InverseDynamics.embed))
    pad = -len(flat) % chunk
    flat = np.concatenate([flat, np.zeros((pad, *flat.shape[1:]), flat.dtype)])
    out = np.concatenate([np.asarray(embed(encoder_params, flat[i:i + chunk])) for i in range(0, len(flat), chunk)])
    return out[: len(out) - pad].reshape(*frames.shape[:2], -1)


def load_transitions(cfg: IDMTrainConfig, model: InverseDynamics, encoder_params=None) -> Transitions:
    from a2a_jax.data.loaders import Demos

    eps = Demos(cfg.data.path).episodes(cfg.data.tasks, cfg.data.policies)
    inputs = eps.frames if encoder_params is None else embed_all(model, encoder_params, eps.frames)
    return Transitions(inputs, eps.actions, transition_index(eps.length, eps.actions.shape[1]))


def batch_rows(step: int, n: int, batch_size: int, seed: int) -> np.ndarray:
    """Transition rows of (0-based) step ``step``: epoch-wise permutations, last partial batch dropped."""
    per_epoch = n // batch_size
    epoch, i = divmod(step, per_epoch)
    return np.random.default_rng((seed, epoch)).permutation(n)[i * batch_size:(i + 1) * batch_size]


def pair_gaps(step: int, batch_size: int, max_gap: int, seed: int) -> np.ndarray | None:
    """The frame gaps of (0-based) step ``step``'s pairs, uniform in [1, max_gap]; None when max_gap is 1."""
    if max_gap == 1:
        return None
    return np.random.default_rng((seed, step, 1)).integers(1, max_gap + 1, batch_size)


def _loss(model: InverseDynamics, params, frozen, x0, x1, action):
    if frozen is None:
        pred = model.apply({"params": params}, x0, x1)
    else:
        pred = model.apply({"params": params}, jnp.concatenate([x0, x1], -1), method=InverseDynamics.head_only)
    return jnp.mean((pred - action) ** 2)


@functools.partial(jax.jit, static_argnames=("model", "tx"), donate_argnums=0)
def train_step(state: IDMState, x0, x1, action, *, model: InverseDynamics, tx: optax.GradientTransformation):
    """One AdamW update on a batch; x0, x1: frames (B, H, W, 3) or embeddings (B, D)."""
    frozen = None if model.config.encoder == "conv" else True
    loss, grads = jax.value_and_grad(lambda p: _loss(model, p, frozen, x0, x1, action))(state.params)
    updates, opt_state = tx.update(grads, state.opt_state, state.params)
    return IDMState(state.step + 1, optax.apply_updates(state.params, updates), opt_state), \
        {"loss": loss, "grad_norm": optax.tree.norm(grads)}


def initial_state(cfg: IDMTrainConfig, model: InverseDynamics, frame_hw) -> IDMState:
    params = init_idm(model, init_key(cfg.seed), frame_hw)
    if cfg.model.frozen_encoder:
        params = {"head": params["head"]}
    return IDMState(jnp.zeros((), jnp.int32), params, optimizer(cfg).init(params))


@dataclasses.dataclass
class IDMTrainResult:
    run_dir: pathlib.Path
    state: IDMState
    losses: list[float]  # one per step run in this call
    start_step: int
    total_steps: int


def train_idm(cfg: IDMTrainConfig, data: Transitions | None = None) -> IDMTrainResult:
    """Trains (or resumes) the inverse dynamics model; see the module docstring."""
    run_dir = pathlib.Path(cfg.out_dir)
    with output_lock(run_dir):
        return _train_idm(cfg, data, run_dir)


def _train_idm(cfg: IDMTrainConfig, data: Transitions | None, run_dir: pathlib.Path) -> IDMTrainResult:
    model = InverseDynamics(cfg.model)
    frozen = load_frozen_encoder(cfg.model) if cfg.model.frozen_encoder else None
    data = data if data is not None else load_transitions(cfg, model, frozen)
    if len(data.index) < cfg.batch_size:
        raise ConfigError(f"{cfg.data.path} holds {len(data.index)} transitions, fewer than batch_size={cfg.batch_size}")
    store = Checkpoints(run_dir, cfg.keep_checkpoints)
    frame_hw = data.inputs.shape[2:4] if frozen is None else (cfg.model.vit.image_size,) * 2
    state = jax.device_put(initial_state(cfg, model, frame_hw), jax.devices()[0])
    latest = resume(store, cfg, must_match=RESUME_MUST_MATCH, tag="idm")
    if latest is not None:
        state = store.restore(latest, state)
    n = len(data.index)
    total = cfg.epochs * (n // cfg.batch_size)
    print(f"[idm] encoder {cfg.model.encoder}{' (frozen)' if frozen is not None else ''}, {n} transitions, "
          f"{cfg.epochs} epochs = {total} steps of batch {cfg.batch_size}, out {run_dir}", flush=True)
    tx, start = optimizer(cfg), int(state.step)
    log = StepLog(run_dir, latest, "idm", total=total, every=cfg.log_every, start=start,
                  what=lambda step: f"training epoch {(step - 1) * cfg.batch_size // n + 1}")

    def step_fn(state: IDMState, step: int):
        x0, x1, action = data.batch(batch_rows(step - 1, n, cfg.batch_size, cfg.seed),
                                    pair_gaps(step - 1, cfg.batch_size, cfg.data.max_gap, cfg.seed))
        return train_step(state, x0, x1, action, model=model, tx=tx)

    hooks = Hooks(log=log, save=store.save, ckpt_every=cfg.ckpt_every, what="IDM loss", close=(log.close,))
    state = train_loop(state, range(start + 1, total + 1), step_fn, hooks, store)
    return IDMTrainResult(run_dir, state, log.losses, start, total)


def _abstract_state(cfg: IDMTrainConfig, model: InverseDynamics) -> IDMState:
    size = cfg.model.conv.image_size if cfg.model.encoder == "conv" else cfg.model.vit.image_size
    return jax.eval_shape(lambda: initial_state(cfg, model, (size, size)))


def idm_model(cfg: IDMTrainConfig) -> InverseDynamics:
    return InverseDynamics(cfg.model)


# a run of this trainer for a2a_jax.checkpoints.load_run (its parameters with the encoder: idm_params)
IDM_RUN = RunKind(IDMTrainConfig, idm_model, _abstract_state, "train-idm")


def idm_params(run: LoadedRun) -> dict:
    """The parameters {"encoder", "head"} of a loaded IDM run (a frozen encoder loaded from its folder)."""
    cfg = run.config
    return run.state.params if not cfg.model.frozen_encoder else {**run.state.params,
                                                                  "encoder": load_frozen_encoder(cfg.model)}


def untrained_idm(cfg: IDMTrainConfig) -> pathlib.Path:
    """An IDM run of ``cfg`` (conv encoder) at ``cfg.out_dir``: ``config.yaml`` + checkpoint 0 holding
    its random initialisation, for tests and benchmarks (its actions are noise)."""
    import yaml

    from a2a_jax.config import to_dict

    run_dir = pathlib.Path(cfg.out_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    store = Checkpoints(run_dir, cfg.keep_checkpoints)
    store.save(0, initial_state(cfg, InverseDynamics(cfg.model), (cfg.model.conv.image_size,) * 2))
    store.close()
    return run_dir


def idm_action_fn(model: InverseDynamics, params):
    """Jitted ``(frame, next_frame) uint8 (B, H, W, 3) -> action (B, 4)`` clipped to [-1, 1]."""
    return jax.jit(lambda f0, f1: jnp.clip(model.apply({"params": params}, f0, f1), -1.0, 1.0))
