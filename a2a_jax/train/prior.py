"""The stand-in "internet" prior: a text-conditioned latent video diffusion model trained here on a
"web" corpus of all 50 MetaWorld v3 tasks in another visual domain, used as the large model of
:mod:`a2a_jax.composition` wherever a real AnimateDiff cannot be had.

The pieces (what a caller needs):

* **Corpus**: ``a2a collect config=collect_corpus`` -> ``outputs/corpus`` (metaworld's scripted
  policies on its CPU envs, camera corner3, recoloured and relit: ``render.web_look``; 64x64
  frames, one every 3 env steps; each task captioned by :func:`a2a_jax.prompts.corpus_captions`,
  which for the paper's 14 tasks is exactly their AnimateDiff prompt of ``configs/prompts.yaml``).
* **Codec**: :func:`prior_codec` = the weight-free stand-in codec of
  :mod:`a2a_jax.planning.codec` with pooling factor ``codec_factor`` (4): uint8 frames
  (B, F, 64, 64, 3) <-> latents (B, F, 16, 16, 4); decoded frames are the input blurred to 16x16,
  where the arm and the task's object stay visible. The in-domain model composed with the prior
  must work in the same codec (same ``frame_size``, latent size 16, 8 frames).
* **Text**: :func:`prior_text` = the stand-in text embedder (a fixed random (``text_len``,
  ``model.text_dim``) array per prompt, seeded by its CRC32). The prior knows a prompt only if it
  was trained on it verbatim, so plan with the task's caption: ``corpus_captions()[task]``
  (= ``prompts_for(task).animatediff`` for the 14 tasks of the paper's table).
* **Model**: an :class:`a2a_jax.models.indomain_unet.IndomainUNet` (``PriorConfig.model``: 8 future
  frames conditioned on frame 0's latent, cross-attention to the text) on the SD noise schedule
  (``ScheduleConfig()``: linear 0.00085..0.012 over 1000 steps, the in-domain model's), so its
  ε composes with the in-domain model's term for term.

Use::

    from a2a_jax.train.prior import load_prior
    prior = load_prior()                       # the shipped checkpoint (a2a_jax/assets/prior)
    large = prior.score_model                  # composition.ScoreModel, jittable, 8 frames, 16x16
    z0 = prior.codec.encode(frames[:, None])[:, 0]                   # uint8 (B, 64, 64, 3) -> (B, 16, 16, 4)
    cond = {"small": indomain_cond, "large": prior.cond(captions, z0)}
    fn, jittable = composed_eps_fn(CompositionConfig("ipa"), small, large)
    plan = prior.codec.decode(ddim_sample(fn, schedule, x_T, cond, num_steps=10, jit=jittable))

``prior.cond(prompts, frame_latents (B, 16, 16, 4)) -> {"frame", "text"}`` is the ``cond`` its
``pair_fn`` takes (the unconditional half zeroes the text). Mode ``finetune`` = the prior after
:func:`finetune_prior` (continued training on in-domain clips), loaded the same way.

A prior folder (:func:`save_prior` / :func:`load_prior`): ``prior.yaml`` (the :class:`PriorConfig`,
the training step, and the sha256 of the weights), ``params.msgpack`` (the EMA parameters,
float16), and, for a trained one, ``metrics.csv`` (its training log) and ``README.md`` (the command
that reproduces it). ``a2a train-prior`` (``configs/train_prior.yaml``) builds the corpus' latent
cache, trains with :func:`a2a_jax.train.indomain.train` and exports such a folder.
"""

from __future__ import annotations

import dataclasses
import hashlib
import pathlib
import shutil
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import yaml
from flax import serialization

from a2a_jax.checkpoints import Checkpoints, load_run
from a2a_jax.composition import ScoreModel, indomain_score_model
from a2a_jax.config import ConfigError, from_dict, to_dict
from a2a_jax.diffusion.schedule import ScheduleConfig, schedule_from_config
from a2a_jax.errors import UserError
from a2a_jax.models.indomain_unet import IndomainUNet, IndomainUNetConfig, init_params
from a2a_jax.planning.codec import FrameCodec, latent_cache_from_demos, standin_codec, standin_text
from a2a_jax.train.indomain import (
    IndomainTrainConfig,
    LatentClips,
    OptimConfig,
    init_key,
    state_from_params,
    train,
)

DEFAULT_PRIOR = pathlib.Path(__file__).parents[1] / "assets" / "prior"  # a2a_jax/assets/prior
PARAMS_FILE, CONFIG_FILE, LOG_FILE = "params.msgpack", "prior.yaml", "metrics.csv"

PRIOR_MODEL = IndomainUNetConfig(
    frames=8, latent_size=16, latent_channels=4, model_channels=32, num_res_blocks=1, channel_mult=(1, 2, 2),
    attention_resolutions=(2, 4), head_channels=16, norm_groups=8, text_dim=64, max_text_len=16,
    resampler_depth=1, resampler_latents=8, resampler_mean_pooled=2, resampler_heads=2, resampler_head_dim=32,
    cross_attention=True, prediction="v_prediction",  # v: an ε model trained this briefly samples colour noise
)


@dataclasses.dataclass(frozen=True)
class PriorConfig:
    """The prior's model, noise schedule, codec and text embedding (everything a folder records)."""

    model: IndomainUNetConfig = PRIOR_MODEL
    schedule: ScheduleConfig = ScheduleConfig()
    frame_size: int = 64  # frames are (frame_size, frame_size, 3) uint8
    codec_factor: int = 4  # stand-in codec pooling: latents are frame_size / codec_factor wide
    text_len: int = 8  # stand-in text tokens per prompt

    def __post_init__(self):
        if self.frame_size % self.codec_factor or self.frame_size // self.codec_factor != self.model.latent_size:
            raise ConfigError(f"prior frame_size {self.frame_size} / codec_factor {self.codec_factor} must equal "
                              f"model.latent_size {self.model.latent_size}")
        if not 1 <= self.text_len <= self.model.max_text_len:
            raise ConfigError(f"prior text_len must be in [1, model.max_text_len={self.model.max_text_len}], "
                              f"got {self.text_len}")


def prior_codec(cfg: PriorConfig) -> FrameCodec:
    """The codec the prior works in: uint8 (B, F, S, S, 3) <-> (B, F, S/factor, S/factor, 4)."""
    return standin_codec(cfg.codec_factor)


def prior_text(cfg: PriorConfig, prompts: Sequence[str]) -> np.ndarray:
    """float32 (B, text_len, text_dim) stand-in embeddings of ``prompts``."""
    return standin_text(list(prompts), cfg.text_len, cfg.model.text_dim)


@dataclasses.dataclass(frozen=True, eq=False)
class Prior:
    """A prior's config and (float32) parameters, with what composing and planning with it need."""

    config: PriorConfig
    params: Any
    step: int = 0  # training steps behind ``params`` (0: random)

    @property
    def model(self) -> IndomainUNet:
        return IndomainUNet(self.config.model)

    @property
    def codec(self) -> FrameCodec:
        return prior_codec(self.config)

    @property
    def score_model(self) -> ScoreModel:
        """The prior as a jittable ScoreModel named "prior" (8 frames, (16, 16) latents, SD schedule)."""
        small = indomain_score_model(self.model, self.params, schedule_from_config(self.config.schedule))
        return dataclasses.replace(small, name="prior")

    def cond(self, prompts: Sequence[str], frame_latents) -> dict:
        """``{"frame": (B, h, w, 4), "text": (B, text_len, text_dim)}`` for ``score_model.pair_fn``."""
        frame = jnp.asarray(frame_latents, jnp.float32)
        if frame.shape != (len(prompts), *self.score_model.latent_hw, self.config.model.latent_channels):
            raise ValueError(f"frame_latents must be (B={len(prompts)}, h, w, C) in the prior's codec, "
                             f"got {tuple(frame.shape)}")
        return {"frame": frame, "text": jnp.asarray(prior_text(self.config, prompts))}


def init_prior(cfg: PriorConfig = PriorConfig(), key: jax.Array | None = None) -> Prior:
    """A randomly initialised prior (``key`` default: ``init_key(0)``)."""
    key = init_key(0) if key is None else key
    return Prior(cfg, init_params(IndomainUNet(cfg.model), key, text_len=cfg.text_len))


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def save_prior(prior: Prior, path: str | pathlib.Path) -> pathlib.Path:
    """Writes ``prior.yaml`` and ``params.msgpack`` (float16) into the folder ``path``."""
    path = pathlib.Path(path)
    path.mkdir(parents=True, exist_ok=True)
    half = jax.tree.map(lambda a: np.asarray(a, np.float16), prior.params)
    data = serialization.msgpack_serialize(half)
    (path / PARAMS_FILE).write_bytes(data)
    meta = {"config": to_dict(prior.config), "step": int(prior.step), "params_sha256": _sha256(data)}
    (path / CONFIG_FILE).write_text(yaml.safe_dump(meta, sort_keys=False))
    return path


def prior_digest(path: str | pathlib.Path = DEFAULT_PRIOR) -> str:
    """A prior folder's identity: the sha256 of its weights recorded in ``prior.yaml`` (which
    :func:`load_prior` checks against ``params.msgpack``)."""
    return str((yaml.safe_load((pathlib.Path(path) / CONFIG_FILE).read_text()) or {}).get("params_sha256", ""))


def load_prior(path: str | pathlib.Path = DEFAULT_PRIOR) -> Prior:
    """The prior in folder ``path`` (default: the shipped one). A missing, corrupt or mismatched
    folder raises UserError naming the file."""
    path = pathlib.Path(path)
    for name in (CONFIG_FILE, PARAMS_FILE):
        if not (path / name).is_file():
            raise UserError(f"prior folder {str(path)!r} has no {name}; point at a folder written by "
                            "a2a train-prior (or a2a_jax.train.prior.save_prior)")
    meta = yaml.safe_load((path / CONFIG_FILE).read_text()) or {}
    if "config" not in meta:
        raise UserError(f"{path / CONFIG_FILE} has no 'config'; rewrite the folder with a2a train-prior")
    cfg = from_dict(PriorConfig, meta["config"], where=f"{path / CONFIG_FILE}: ")
    data = (path / PARAMS_FILE).read_bytes()
    if meta.get("params_sha256") != _sha256(data):
        raise UserError(f"{path / PARAMS_FILE} does not match the sha256 in {path / CONFIG_FILE} (corrupt or "
                        "replaced); restore the folder or retrain it with a2a train-prior")
    target = jax.eval_shape(lambda: init_params(IndomainUNet(cfg.model), jax.random.key(0), text_len=cfg.text_len))
    try:
        params = serialization.from_state_dict(target, serialization.msgpack_restore(data))
    except (ValueError, KeyError, TypeError) as e:
        raise UserError(f"{path / PARAMS_FILE} does not fit the model of {path / CONFIG_FILE}: {e}") from None
    wrong = [jax.tree_util.keystr(k) for k, (a, b) in
             zip(jax.tree_util.tree_flatten_with_path(target)[0], zip(jax.tree.leaves(target), jax.tree.leaves(params)))
             if a.shape != np.shape(b)]
    if wrong:
        raise UserError(f"{path / PARAMS_FILE}: parameters {wrong[:3]} have other shapes than the model of "
                        f"{path / CONFIG_FILE}; rewrite the folder with a2a train-prior")
    params = jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), params)
    return Prior(cfg, params, int(meta.get("step", 0)))


# ------------------------------------------------------------------------------------- training


@dataclasses.dataclass(frozen=True)
class PriorTrainConfig:
    """``a2a train-prior``: corpus -> latent episodes -> ``clips`` training clips -> train -> export."""

    prior: PriorConfig = PriorConfig()
    corpus: str = "outputs/corpus"  # an a2a collect dataset (configs/collect_corpus.yaml)
    latents: str = ""  # the corpus encoded once (corpus_latents); "" = <out_dir>/corpus_latents.npz
    clips: int = 20000  # training clips (1 + 8 frames) drawn from the encoded episodes
    steps: int = 20000  # optimizer steps in all
    batch_size: int = 64  # clips per step
    optim: OptimConfig = OptimConfig(lr=3e-4)
    text_drop_prob: float = 0.1  # probability of the empty caption per clip (classifier-free guidance)
    min_snr_gamma: float | None = 5.0  # min-SNR loss weighting gamma (null: plain L2 on the model's target)
    precision: str = "float32"  # compute dtype (float32 | bfloat16)
    seed: int = 0  # seeds init, clips, noise and timesteps
    out_dir: str = "runs/prior"  # run folder: checkpoints, logs
    resume: bool = False  # continue the run in out_dir from its newest checkpoint
    devices: int = 1  # data-parallel devices (0: all)
    log_every: int = 100  # steps between log lines
    ckpt_every: int = 2000  # steps between checkpoints
    sample_every: int = 5000  # steps between sample GIFs (0: never)
    export: str = ""  # the prior folder written at the end; "" = <out_dir>/prior


def corpus_latents(corpus: str | pathlib.Path, cfg: PriorConfig, tasks: Sequence[str] | None = None,
                   batch: int = 256) -> dict[str, np.ndarray]:
    """Every frame of the corpus at ``corpus`` encoded once with the prior's codec: ``latents``
    float16 (E, T+1, h, w, 4) (zeros past each episode's end), ``length`` (E,), ``task`` and
    ``caption`` (E,) str (the corpus' AnimateDiff-style prompt of each episode)."""
    from a2a_jax.data.loaders import Demos

    eps = Demos(corpus).episodes(tasks)
    if eps.frames.shape[2:4] != (cfg.frame_size,) * 2:
        raise ConfigError(f"corpus {str(corpus)!r} has {eps.frames.shape[2:4]} frames; the prior codes "
                          f"{cfg.frame_size}x{cfg.frame_size} (render.height/width at collection)")
    codec = prior_codec(cfg)
    flat = eps.frames.reshape((-1, 1) + eps.frames.shape[2:])
    z = np.concatenate([np.asarray(codec.encode(jnp.asarray(flat[i:i + batch]))) for i in range(0, len(flat), batch)])
    z = z.reshape(eps.frames.shape[:2] + z.shape[2:])
    valid = np.arange(z.shape[1])[None] <= eps.length[:, None]
    z = np.where(valid[..., None, None, None], z, 0).astype(np.float16)
    captions = np.array([eps.prompts[t]["animatediff"] for t in eps.task])
    return {"latents": z, "length": eps.length.astype(np.int32), "task": eps.task.astype(str), "caption": captions}


def save_corpus_latents(path: str | pathlib.Path, arrays: dict[str, np.ndarray]) -> None:
    np.savez_compressed(path, **arrays)


def load_corpus_latents(path: str | pathlib.Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except (OSError, ValueError) as e:
        raise UserError(f"cannot read corpus latents {str(path)!r} ({e}); delete it to re-encode the corpus") from None
    missing = {"latents", "length", "task", "caption"} - set(arrays)
    if missing:
        raise UserError(f"corpus latents {str(path)!r} lack {sorted(missing)}; delete it to re-encode the corpus")
    return arrays


def training_clips(episodes: dict[str, np.ndarray], cfg: PriorConfig, n: int, seed: int = 0) -> LatentClips:
    """``n`` clips of 1 + ``model.frames`` latent frames from encoded episodes (:func:`corpus_latents`),
    each from a uniformly drawn episode, frames spread evenly from a random start to the episode's
    end (AVDC's sampling, :func:`a2a_jax.data.loaders.clip_frame_indices`), with the prior's text."""
    from a2a_jax.data.loaders import clip_frame_indices

    rng = np.random.default_rng(seed)
    ep = rng.integers(0, len(episodes["length"]), n)
    index = clip_frame_indices(rng, episodes["length"][ep], 1 + cfg.model.frames)
    latents = episodes["latents"][ep[:, None], index].astype(np.float32)
    captions = [str(c) for c in episodes["caption"][ep]]
    return LatentClips(latents, prior_text(cfg, captions), tuple(captions))


def indomain_train_config(cfg: PriorTrainConfig) -> IndomainTrainConfig:
    """The :class:`IndomainTrainConfig` that trains the prior of ``cfg`` in ``cfg.out_dir``."""
    return IndomainTrainConfig(
        model=cfg.prior.model, schedule=cfg.prior.schedule, optim=cfg.optim,
        data=dataclasses.replace(IndomainTrainConfig().data, synthetic_text_len=cfg.prior.text_len), steps=cfg.steps, batch_size=cfg.batch_size,
        text_drop_prob=cfg.text_drop_prob, min_snr_gamma=cfg.min_snr_gamma, precision=cfg.precision, seed=cfg.seed,
        out_dir=cfg.out_dir, resume=cfg.resume, devices=cfg.devices, log_every=cfg.log_every,
        ckpt_every=cfg.ckpt_every, keep_checkpoints=2, sample_every=cfg.sample_every)


REPRODUCE = """# A stand-in prior

Trained by

    a2a train-prior{overrides}

on {source} ({episodes} episodes of {tasks} tasks); step {step}. `metrics.csv` is its training log
(step, loss, grad_norm, steps_per_s). Load it with `a2a_jax.train.prior.load_prior(<this folder>)`.
"""


def train_prior(cfg: PriorTrainConfig, overrides: Sequence[str] = ()) -> Prior:
    """Encodes the corpus once (kept at ``cfg.latents``), draws the clips, trains (or resumes) with
    :func:`a2a_jax.train.indomain.train`, and exports the EMA prior to ``cfg.export``."""
    run_dir = pathlib.Path(cfg.out_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    latents_path = pathlib.Path(cfg.latents or run_dir / "corpus_latents.npz")
    if latents_path.is_file():
        print(f"[prior] corpus latents: {latents_path} (kept)")
        episodes = load_corpus_latents(latents_path)
    else:
        episodes = corpus_latents(cfg.corpus, cfg.prior)
        save_corpus_latents(latents_path, episodes)
        print(f"[prior] encoded {len(episodes['length'])} corpus episodes -> {latents_path}")
    clips = training_clips(episodes, cfg.prior, cfg.clips, cfg.seed)
    result = train(indomain_train_config(cfg), clips)
    prior = Prior(cfg.prior, result.state.ema_params, int(result.state.step))
    export = pathlib.Path(cfg.export or run_dir / "prior")
    save_prior(prior, export)
    shutil.copyfile(run_dir / LOG_FILE, export / LOG_FILE)
    local = ("resume=", "config=", "out_dir=", "export=", "latents=", "corpus=")  # where, not what
    last = {o.split("=", 1)[0]: o for o in overrides if not o.startswith(local)}  # a repeated key: its last value
    source = f"the corpus latents `{latents_path}`" if cfg.latents else f"the corpus `{cfg.corpus}`"
    (export / "README.md").write_text(REPRODUCE.format(
        overrides="".join(f" {o}" for o in last.values()), source=source, episodes=len(episodes["length"]),
        tasks=len(set(episodes["task"])), step=prior.step))
    print(f"[prior] exported step {prior.step} to {export}")
    return prior


def export_checkpoint(run_dir: str | pathlib.Path, out: str | pathlib.Path, step: int | None = None,
                      codec_factor: int = PriorConfig.codec_factor) -> Prior:
    """A prior folder at ``out`` from checkpoint ``step`` (default: the newest) of an ``a2a
    train-prior`` run in ``run_dir`` (EMA weights, the run's training log up to now), e.g. to plan
    with a prior whose training is still going on; ``codec_factor`` as the run's ``prior.codec_factor``
    (the run folder does not record it)."""
    from a2a_jax.train.indomain import INDOMAIN_RUN

    run_dir = pathlib.Path(run_dir)
    if step is None and not Checkpoints(run_dir).steps():
        raise UserError(f"{run_dir / 'checkpoints'} holds no checkpoint; train first (a2a train-prior out_dir={run_dir})")
    run = load_run(run_dir, INDOMAIN_RUN, step)
    params, tcfg, step = run.state.ema_params, run.config, run.step
    cfg = PriorConfig(model=tcfg.model, schedule=tcfg.schedule, frame_size=tcfg.model.latent_size * codec_factor,
                      codec_factor=codec_factor, text_len=tcfg.data.synthetic_text_len)
    prior = Prior(cfg, params, int(step))
    save_prior(prior, out)
    if (run_dir / LOG_FILE).is_file():
        shutil.copyfile(run_dir / LOG_FILE, pathlib.Path(out) / LOG_FILE)
    return prior


def finetune_prior(prior: Prior, clips: LatentClips, out_dir: str | pathlib.Path, *, steps: int,
                   batch_size: int = 16, lr: float = 1e-4, seed: int = 0, resume: bool = False) -> Prior:
    """Mode ``finetune``: the prior trained on for ``steps`` more steps on (in-domain) ``clips``
    (:func:`indomain_clips`), in run directory ``out_dir``: the prior's parameters are written as
    the run's step-0 checkpoint, then :func:`a2a_jax.train.indomain.train` resumes from it (a
    killed finetune resumes with ``resume=True``). Returns the EMA prior."""
    run_dir = pathlib.Path(out_dir)
    tcfg = IndomainTrainConfig(
        model=prior.config.model, schedule=prior.config.schedule, optim=OptimConfig(lr=lr), steps=steps,
        batch_size=batch_size, seed=seed, out_dir=str(run_dir), resume=True, log_every=max(1, min(50, steps)),
        ckpt_every=max(1, steps), keep_checkpoints=2, sample_every=0,
        data=dataclasses.replace(IndomainTrainConfig().data, synthetic_text_len=prior.config.text_len))
    store = Checkpoints(run_dir)
    if not store.steps():
        store.save(0, state_from_params(prior.params, tcfg.optim))
        store.close()
        (run_dir / "config.yaml").write_text(yaml.safe_dump(to_dict(tcfg), sort_keys=False))
    elif not resume:
        raise ConfigError(f"{run_dir} already holds a finetune run; pass resume=True or another out_dir")
    result = train(tcfg, clips)
    return Prior(prior.config, result.state.ema_params, prior.step + int(result.state.step))


def indomain_clips(demos: str | pathlib.Path, prior: Prior, clips: int, *, tasks: Sequence[str] | None = None,
                   seed: int = 0) -> LatentClips:
    """``clips`` in-domain clips of the demos at ``demos`` in the prior's codec, with the prior's
    text of each task's AnimateDiff prompt (its corpus caption): the data of :func:`finetune_prior`."""
    c = prior.config
    return latent_cache_from_demos(str(demos), prior.codec, frames=c.model.frames, clips=clips, text_len=c.text_len,
                                   text_dim=c.model.text_dim, tasks=tasks, seed=seed, prompt_key="animatediff",
                                   text_fn=lambda p: prior_text(c, p))
