"""Training the in-domain latent video model: ``a2a train-indomain [config=NAME] [key=value ...]``.

Data (``data.path``): a latent cache (:mod:`a2a_jax.data.latents`, one ``.npz``); or a
demonstration dataset folder (``a2a collect``), whose clips are encoded once into the latent
cache ``data.cache`` (default ``<out_dir>/latents.npz``; 1 + F frames spread over an episode as
AVDC, ``data.clips`` of them, frames -> latents by ``data.codec``: ``standin`` (no weights) or
``animatediff`` = the SD VAE of the AnimateDiff config file ``data.animatediff``; prompts by
``data.text_encoder``) and reused by the next run with the same source; or ``""``: a synthetic
cache of moving blobs (``synthetic_clips``), so ``a2a train-indomain config=indomain_tiny`` runs
on CPU.

Training (paper table + official AVDC trainer): ε-prediction L2 (``model.prediction``: official
ε; ``v_prediction`` trains v) with min-SNR-5 weights (``min_snr_gamma``; null for plain L2),
AdamW (betas 0.9/0.99, no weight decay = AVDC's Adam), gradient clipping at 1.0, text dropped (× 0) with probability 0.1 for classifier-free guidance,
EMA of the parameters (decay 0.99) updated every 10 steps, after ema_pytorch's warm-up (a copy for
the first 100 steps, then a decay ramping up to 0.99). ``precision=bfloat16`` computes in
bf16 with float32 parameters, norms, softmax and loss.

Outputs under ``out_dir`` (locked for the run; :mod:`a2a_jax.run_folder`, :mod:`a2a_jax.checkpoints`, :mod:`a2a_jax.train_loop`):
``config.yaml``; ``checkpoints/<step>`` (orbax, atomic, with its sha256 in ``checksums.json``); ``metrics.csv`` and ``metrics.jsonl``
(step, loss, grad_norm, steps_per_s); TensorBoard events in ``tb/`` when ``tensorboardX`` is
importable; ``samples/step_XXXXXXX.gif`` (EMA model, DDIM with guidance; ground truth left, sample
right, latents shown through a linear latent->RGB preview). ``resume=true`` restores the newest
checkpoint and continues bit-exactly: the batch, timesteps and noise of step s are drawn from
``fold_in(key(seed), s)``; a checkpoint that does not verify is named and set aside, and the run
resumes from the newest that does. A non-finite loss stops the run naming the step and the last
good checkpoint.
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
from jax.sharding import NamedSharding

from a2a_jax import rng
from a2a_jax.checkpoints import Checkpoints, RunKind, resume
from a2a_jax.config import ConfigError, setting
from a2a_jax.data.latents import LATENT_RGB, LatentClips, load_latent_cache, save_latent_cache, synthetic_clips
from a2a_jax.diffusion.loss import denoising_loss, draw_noise
from a2a_jax.diffusion.sampling import SamplerConfig, sample
from a2a_jax.diffusion.schedule import NoiseSchedule, ScheduleConfig, schedule_from_config
from a2a_jax.errors import MissingFileError
from a2a_jax.models.indomain_unet import (
    IndomainUNet,
    IndomainUNetConfig,
    drop_text,
    eps_fn,
    init_params,
    net_fn,
    param_count,
)
from a2a_jax.parallel import batch_sharding, check_divisible, device_mesh, replicate, replicated
from a2a_jax.run_folder import output_lock
from a2a_jax.runtime import unet_train_compiler_options
from a2a_jax.train_loop import Hooks, StepLog, init_key, train_loop

PRECISIONS = {"float32": jnp.float32, "bfloat16": jnp.bfloat16}


@dataclasses.dataclass(frozen=True)
class OptimConfig:
    lr: float = setting(1e-4, min=0)  # Adam learning rate
    b1: float = setting(0.9, min=0, max=1)  # Adam beta1
    b2: float = setting(0.99, min=0, max=1)  # Adam beta2
    weight_decay: float = setting(0.0, min=0)  # decoupled weight decay
    grad_clip: float = setting(1.0, min=0)  # global gradient-norm clip (0: none)
    ema_decay: float = setting(0.99, min=0, max=1)  # EMA decay of the sampling parameters
    ema_every: int = setting(10, min=1)  # steps between EMA updates
    ema_start: int = setting(100, min=0)  # the EMA copies the parameters up to this step, then
    ema_power: float = setting(2 / 3, min=0)  # its decay ramps as 1 - (1 + n)^-power up to ema_decay (ema_pytorch)


@dataclasses.dataclass(frozen=True)
class DataConfig:
    path: str = ""  # latent cache (.npz), or a demos dataset folder (encoded into `cache`); "": synthetic blobs
    synthetic_clips: int = setting(64, min=1)  # synthetic clips when path is empty
    synthetic_text_len: int = setting(8, min=1)  # token count of stand-in text embeddings (synthetic and demos caches)
    text_encoder: str = ""  # prompt embeddings of caches and planning: "" stand-in; a CLIP text folder (ports.clip_text)
    cache: str = ""  # demos only: the latent cache to build / reuse; "" = <out_dir>/latents.npz
    clips: int = 1024  # demos only: clips encoded into the cache
    codec: str = "standin"  # demos only: frames -> latents, "standin" | "animatediff" (the VAE of `animatediff`)
    animatediff: str = ""  # demos + codec animatediff: the large model whose VAE encodes (a2a_jax.pretrained.resolve_large name)
    success_only: bool = True  # demos only: clips of successful episodes


@dataclasses.dataclass(frozen=True)
class IndomainTrainConfig:
    model: IndomainUNetConfig = IndomainUNetConfig()
    schedule: ScheduleConfig = ScheduleConfig()
    optim: OptimConfig = OptimConfig()
    sampler: SamplerConfig = SamplerConfig()
    data: DataConfig = DataConfig()
    steps: int = setting(60000, min=1)  # optimizer steps in all (a resumed run continues to this step)
    batch_size: int = setting(16, min=1)  # clips per step (split over devices)
    microbatches: int = setting(1, min=1)  # sequential parts of a step's batch per device (gradient accumulation: memory / n)
    text_drop_prob: float = setting(0.1, min=0, max=1)  # unconditional clips' share (classifier-free guidance)
    min_snr_gamma: float | None = setting(5.0, min=0)  # min-SNR loss weight gamma (AVDC); null: plain L2
    precision: str = setting("float32", choices=tuple(PRECISIONS))  # compute dtype (parameters stay float32)
    seed: int = 0  # seeds initialization, batches and noise
    out_dir: str = "runs/indomain"  # run folder: checkpoints, logs, samples, config.yaml
    resume: bool = False  # continue the run in out_dir from its newest checkpoint
    devices: int = setting(1, min=0)  # data-parallel over this many devices (0: all; see a2a_jax.parallel)
    log_every: int = setting(50, min=1)  # steps between log lines
    ckpt_every: int = setting(2500, min=1)  # steps between checkpoints
    keep_checkpoints: int = setting(3, min=1)  # newest checkpoints kept
    sample_every: int = setting(2500, min=0)  # steps between sample GIFs (0: none)
    num_samples: int = setting(2, min=0)  # clips sampled into each GIF


# the fields that change what step s computes (the resume rule of a2a_jax.checkpoints)
RESUME_MUST_MATCH = ("model", "schedule", "optim", "batch_size", "text_drop_prob", "min_snr_gamma", "seed", "precision")


# ----------------------------------------------------------------------------------------- data


def dataset_from_config(cfg: IndomainTrainConfig) -> LatentClips:
    """The clips ``cfg.data`` names: a latent cache, a demos folder's cache (built once), or blobs."""
    m, d = cfg.model, cfg.data
    path = pathlib.Path(d.path) if d.path else None
    if path is None:
        return synthetic_clips(d.synthetic_clips, m.frames, m.latent_size, d.synthetic_text_len, m.text_dim,
                               channels=m.latent_channels, seed=cfg.seed)
    if not path.exists():
        raise MissingFileError(f"data.path {str(path)!r} does not exist; give a latent cache (.npz), a demos folder "
                               "(a2a collect) or data.path=\"\" for synthetic clips")
    if path.is_dir():
        from a2a_jax.data.loaders import Demos

        Demos(path)  # a folder that is not a complete dataset is named here
        return demos_cache(cfg)
    return load_latent_cache(path)


def demos_source(cfg: IndomainTrainConfig) -> dict:
    """What a demos cache of ``cfg`` is encoded from (its manifest's digest, codec, clip count ...)."""
    import hashlib

    d = cfg.data
    manifest = (pathlib.Path(d.path) / "manifest.json").read_bytes()
    return {"demos": str(pathlib.Path(d.path).resolve()), "manifest_sha256": hashlib.sha256(manifest).hexdigest(),
            "codec": d.codec, "animatediff": d.animatediff, "text_encoder": d.text_encoder, "clips": d.clips,
            "frames": cfg.model.frames, "text_len": d.synthetic_text_len, "text_dim": cfg.model.text_dim,
            "success_only": d.success_only, "seed": cfg.seed}


def demos_cache(cfg: IndomainTrainConfig) -> LatentClips:
    """The latent cache of the demos folder ``cfg.data.path``: read from ``data.cache`` when it was
    encoded from the same source (:func:`demos_source`), else encoded now and written there."""
    from a2a_jax.planning.codec import CODECS, latent_cache_from_demos, standin_codec

    d = cfg.data
    cache = pathlib.Path(d.cache) if d.cache else pathlib.Path(cfg.out_dir) / "latents.npz"
    source = demos_source(cfg)
    if cache.is_file():
        clips = load_latent_cache(cache)
        if clips.source == source:
            print(f"[indomain] reusing the latent cache {cache} ({len(clips.latents)} clips encoded from {d.path})",
                  flush=True)
            return clips
        print(f"[indomain] the latent cache {cache} was encoded from another source; re-encoding", flush=True)
    if d.codec not in CODECS:
        raise ConfigError(f"data.codec must be one of {CODECS}, got {d.codec!r}")
    if d.codec == "animatediff":
        if not d.animatediff:
            raise ConfigError("data.codec=animatediff needs data.animatediff= a large model (its VAE encodes)")
        from a2a_jax.planning.codec import animatediff_codec
        from a2a_jax.pretrained import resolve_large
        from ports.animatediff import load_animatediff

        codec = animatediff_codec(load_animatediff(resolve_large(d.animatediff)))
    else:
        codec = standin_codec()
    print(f"[indomain] encoding {d.clips} clips of 1 + {cfg.model.frames} frames from {d.path} ({d.codec} codec) "
          f"into {cache}", flush=True)
    clips = latent_cache_from_demos(d.path, codec, frames=cfg.model.frames, clips=d.clips,
                                    text_len=d.synthetic_text_len, text_dim=cfg.model.text_dim,
                                    text_encoder=d.text_encoder, seed=cfg.seed, success_only=d.success_only)
    clips = dataclasses.replace(clips, source=source)
    save_latent_cache(cache, clips)
    return clips


# ------------------------------------------------------------------------------------ training


@struct.dataclass
class TrainState:
    step: jax.Array  # int32 (): optimizer updates applied so far
    params: Any
    ema_params: Any
    opt_state: Any


def make_optimizer(cfg: OptimConfig) -> optax.GradientTransformation:
    """Clip + AdamW on the raveled parameter vector (a few fused ops instead of a few per leaf)."""
    return optax.flatten(
        optax.chain(
            optax.clip_by_global_norm(cfg.grad_clip),
            optax.adamw(cfg.lr, b1=cfg.b1, b2=cfg.b2, weight_decay=cfg.weight_decay),
        )
    )


def state_from_params(params: Any, optim: OptimConfig) -> TrainState:
    """Step 0 of a run from ``params`` (online and EMA weights alike, a fresh optimizer)."""
    return TrainState(jnp.zeros((), jnp.int32), params, params, make_optimizer(optim).init(params))


@functools.partial(jax.jit, static_argnames=("model", "optim", "text_len"))
def init_state(key: jax.Array, *, model: IndomainUNet, optim: OptimConfig, text_len: int) -> TrainState:
    return state_from_params(init_params(model, key, text_len=text_len), optim)


@functools.partial(
    jax.jit,
    static_argnames=("model", "optim", "batch_size", "text_drop_prob", "min_snr_gamma", "batch_sharding", "microbatches"),
    donate_argnums=0,
)
def train_step(
    state: TrainState,
    latents: jax.Array,
    text: jax.Array,
    schedule: NoiseSchedule,
    seed: jax.Array,
    *,
    model: IndomainUNet,
    optim: OptimConfig,
    batch_size: int,
    text_drop_prob: float,
    min_snr_gamma: float | None,
    batch_sharding: NamedSharding | None = None,
    microbatches: int = 1,
) -> tuple[TrainState, dict[str, jax.Array]]:
    """One AdamW update on a batch drawn from (latents, text) with ``fold_in(key(seed), step)``.
    ``batch_sharding`` splits the drawn batch over devices (data parallel; params replicated).
    ``microbatches`` > 1 computes the batch's gradient in that many sequential parts (a
    ``lax.scan``: activation memory / n) and averages them; the timesteps and noise of part i
    are drawn for the whole batch first, so the update does not depend on n (up to summation order)."""
    k_idx, k_drop, k_loss = jax.random.split(jax.random.fold_in(jax.random.key(seed), state.step), 3)
    idx = jax.random.randint(k_idx, (batch_size,), 0, latents.shape[0])
    clips, txt = latents[idx], text[idx]
    if batch_sharding is not None:
        clips, txt = jax.lax.with_sharding_constraint((clips, txt), batch_sharding)
    keep = jax.random.uniform(k_drop, (batch_size,)) >= text_drop_prob
    txt = txt * keep[:, None, None]

    t, noise = draw_noise(k_loss, schedule, clips[:, 1:].shape)

    def loss_fn(params, part):
        clips, txt, t, noise = part
        return denoising_loss(net_fn(model, params), schedule, clips[:, 1:], {"frame": clips[:, 0], "text": txt}, t,
                              noise, min_snr_gamma=min_snr_gamma, prediction=model.config.prediction)

    batch = (clips, txt, t, noise)
    if microbatches == 1:
        loss, grads = jax.value_and_grad(loss_fn)(state.params, batch)
    else:  # part i = clips i, i + n, i + 2n, ...: each part spans every device's share of the batch
        parts = jax.tree.map(lambda a: jnp.swapaxes(a.reshape(batch_size // microbatches, microbatches, *a.shape[1:]), 0, 1),
                             batch)

        def accumulate(total, part):
            return jax.tree.map(jnp.add, total, jax.value_and_grad(loss_fn)(state.params, part)), None

        zero = (jnp.zeros((), jnp.float32), jax.tree.map(jnp.zeros_like, state.params))
        loss, grads = jax.tree.map(lambda a: a / microbatches, jax.lax.scan(accumulate, zero, parts)[0])
    updates, opt_state = make_optimizer(optim).update(grads, state.opt_state, state.params)
    params = optax.apply_updates(state.params, updates)
    ema = jax.lax.cond(
        state.step % optim.ema_every == 0,
        lambda e: jax.tree.map(lambda a, p: a + (1.0 - ema_decay(optim, state.step)) * (p - a), e, params),
        lambda e: e,
        state.ema_params,
    )
    return TrainState(state.step + 1, params, ema, opt_state), {"loss": loss, "grad_norm": optax.tree.norm(grads)}


def ema_decay(cfg: OptimConfig, n: jax.Array) -> jax.Array:
    """EMA decay at the n-th update (0-based), as ema_pytorch (the official trainer): 0 (a copy) while
    n <= ema_start, then 1 - (1 + n - ema_start - 1)^-ema_power, capped at ema_decay."""
    ramp = 1.0 - (1.0 + jnp.maximum(n - cfg.ema_start - 1, 0).astype(jnp.float32)) ** -cfg.ema_power
    return jnp.where(n <= cfg.ema_start, 0.0, jnp.clip(ramp, 0.0, cfg.ema_decay))


@functools.partial(jax.jit, static_argnames=("model", "sampler"))
def sample_clips(params, frame, text, key, schedule: NoiseSchedule, *, model: IndomainUNet, sampler: SamplerConfig):
    """Samples (``sampler``: DDIM or LCM) of the F future latents given the conditioning frame (B, h, w, 4) and text."""
    c = model.config
    k_init, k_sample = jax.random.split(key)
    x_T = rng.normal(k_init, (frame.shape[0], c.frames, c.latent_size, c.latent_size, c.latent_channels))
    return sample(eps_fn(model, params, schedule), schedule, x_T, {"frame": frame, "text": text}, sampler, null_cond=drop_text,
                  key=k_sample)


# ---------------------------------------------------------------------------------- artifacts

def latents_to_rgb(latents: np.ndarray, scale: int = 4) -> np.ndarray:
    """(..., h, w, 4) latents -> (..., h·scale, w·scale, 3) uint8 preview."""
    rgb = np.clip((latents[..., :4] @ LATENT_RGB + 1.0) * 127.5, 0, 255).astype(np.uint8)
    return rgb.repeat(scale, axis=-3).repeat(scale, axis=-2)


def write_sample_gif(path: pathlib.Path, truth: np.ndarray, sample: np.ndarray, fps: int = 4) -> None:
    """truth, sample: (B, 1+F, h, w, 4). One GIF frame per video frame: rows = clips, [truth | sample]."""
    import imageio.v2 as imageio

    grid = np.concatenate([latents_to_rgb(truth), latents_to_rgb(sample)], axis=-2)  # (B, T, H, 2W, 3)
    frames = np.concatenate(list(grid), axis=-3)  # (T, B·H, 2W, 3)
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(path, list(frames), duration=1000 / fps, loop=0)


# --------------------------------------------------------------------------------------- runs


@dataclasses.dataclass
class TrainResult:
    run_dir: pathlib.Path
    state: TrainState
    losses: list[float]  # one per step run in this call
    start_step: int


def train(cfg: IndomainTrainConfig, dataset: LatentClips | None = None) -> TrainResult:
    """Trains (or resumes) the in-domain model; see the module docstring for what it writes."""
    if cfg.precision not in PRECISIONS:
        raise ConfigError(f"precision must be one of {sorted(PRECISIONS)}, got {cfg.precision!r}")
    run_dir = pathlib.Path(cfg.out_dir)
    with output_lock(run_dir):
        dataset = dataset if dataset is not None else dataset_from_config(cfg)
        dataset.check_model(cfg.model)
        return _train(cfg, dataset, run_dir)


def _train(cfg: IndomainTrainConfig, dataset: LatentClips, run_dir: pathlib.Path) -> TrainResult:
    model = indomain_model(cfg)
    schedule = schedule_from_config(cfg.schedule)
    store = Checkpoints(run_dir, cfg.keep_checkpoints)
    mesh = device_mesh(cfg.devices)
    check_divisible(cfg.batch_size, mesh, "batch_size")
    if (cfg.batch_size // mesh.devices.size) % cfg.microbatches:
        raise ConfigError(f"microbatches={cfg.microbatches} does not split the batch of {cfg.batch_size // mesh.devices.size} "
                          "per device; use a divisor of it")
    split = batch_sharding(mesh) if mesh.devices.size > 1 else None
    # Every input of train_step is committed (replicated over the mesh; one device when devices=1):
    # restored arrays are committed, and a committed/uncommitted mix would recompile. A resumed run
    # restores into the state's shapes without initialising it (init_state's compile is seconds).
    latest = resume(store, cfg, must_match=RESUME_MUST_MATCH, tag="indomain")
    if latest is None:
        state = replicate(init_state(init_key(cfg.seed), model=model, optim=cfg.optim, text_len=dataset.text.shape[1]), mesh)
    else:
        state = store.restore(latest, jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=replicated(mesh)),
                                                   _abstract_state(cfg, model)))
    print(f"[indomain] {param_count(state.params) / 1e6:.2f}M parameters, {len(dataset.latents)} clips, "
          f"{cfg.steps} steps, batch {cfg.batch_size} on {mesh.devices.size} device(s), {cfg.precision}, out {run_dir}")

    latents, text, schedule, seed = replicate((dataset.latents, dataset.text, schedule, np.int32(cfg.seed)), mesh)
    start = int(state.step)
    log = StepLog(run_dir, latest, "indomain", total=cfg.steps, every=cfg.log_every, start=start)

    # a top-level jit around train_step carries the UNet training options (jit refuses them on a
    # train_step nested in another jit, so train_step itself cannot)
    step = jax.jit(lambda state, latents, text, schedule, seed: train_step(
        state, latents, text, schedule, seed, model=model, optim=cfg.optim, batch_size=cfg.batch_size,
        text_drop_prob=cfg.text_drop_prob, min_snr_gamma=cfg.min_snr_gamma, batch_sharding=split,
        microbatches=cfg.microbatches), donate_argnums=0, compiler_options=unet_train_compiler_options())

    def step_fn(state: TrainState, s: int):
        return step(state, latents, text, schedule, seed)

    def report(step: int, state: TrainState) -> None:
        if cfg.sample_every > 0 and (step % cfg.sample_every == 0 or step == cfg.steps):
            _write_samples(run_dir, step, state, dataset, schedule, model, cfg)

    hooks = Hooks(log=log, save=store.save, ckpt_every=cfg.ckpt_every, report=report, close=(log.close,))
    state = train_loop(state, range(start + 1, cfg.steps + 1), step_fn, hooks, store)
    return TrainResult(run_dir, state, log.losses, start)


def _write_samples(run_dir, step, state, dataset, schedule, model, cfg: IndomainTrainConfig) -> None:
    n = min(cfg.num_samples, len(dataset.latents))
    truth = dataset.latents[:n]
    key = jax.random.fold_in(jax.random.key(cfg.seed + 1), step)
    future = sample_clips(state.ema_params, jnp.asarray(truth[:, 0]), jnp.asarray(dataset.text[:n]), key, schedule,
                          model=model, sampler=cfg.sampler)
    sample = np.concatenate([truth[:, :1], np.asarray(future)], axis=1)
    write_sample_gif(run_dir / "samples" / f"step_{step:07d}.gif", truth, sample)


def indomain_model(cfg: IndomainTrainConfig) -> IndomainUNet:
    return IndomainUNet(cfg.model, dtype=PRECISIONS[cfg.precision])


def _abstract_state(cfg: IndomainTrainConfig, model: IndomainUNet) -> TrainState:
    return jax.eval_shape(lambda: init_state(jax.random.key(0), model=model, optim=cfg.optim,
                                             text_len=cfg.data.synthetic_text_len))


# a run of this trainer for a2a_jax.checkpoints.load_run: its ``state.ema_params`` sample, ``state.params`` are the online weights
INDOMAIN_RUN = RunKind(IndomainTrainConfig, indomain_model, _abstract_state, "train-indomain")
