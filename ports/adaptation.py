"""Torch trainers that adapt AnimateDiff itself: direct finetuning of the motion modules and
DreamBooth LoRA on the SD 1.5 UNet + CLIP text encoder (configs and what they write:
:mod:`ports.adaptation_config`), on the loop of :mod:`a2a_jax.train_loop` and the checkpoint rules of :mod:`a2a_jax.checkpoints`.

Shapes: cached clip latents (N, 1+F, h, w, 4) channels-last (the :mod:`a2a_jax.data.latents`
cache) become UNetMotionModel inputs (B, 4, 1+F, h, w) with text embeddings repeated per frame
(B·(1+F), 77, D); stills latents (N, h, w, 4) become UNet2D inputs (B, 4, h, w).
"""

from __future__ import annotations

import contextlib
import dataclasses
import inspect
import json
import pathlib
import re
import shutil
from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F
import yaml

from a2a_jax.checkpoints import CheckpointError, Checkpoints, fields_except, resume
from a2a_jax.config import ConfigError
from a2a_jax.data.latents import LatentCacheError, load_latent_cache, save_latent_cache
from a2a_jax.run_folder import atomic_dir, output_lock
from a2a_jax.train_loop import Hooks, StepLog, train_loop
from ports.adaptation_config import PRECISIONS, AdaptationRunConfig, DreamBoothConfig, FinetuneConfig
from ports.animatediff import (
    DTYPES,
    AnimateDiff,
    AnimateDiffConfig,
    encode_frames,
    encode_prompts,
    load_animatediff,
    load_stable_diffusion,
)
from ports.dlpack import jax_to_torch
from ports.tiny_checkpoints import build_tiny_animatediff

CKPT_NAME = re.compile(r"step_(\d{7})")
# Config fields that may change between a run and its resumption (the resume rule of a2a_jax.checkpoints).
RESUMABLE_CHANGES = ("steps", "resume", "log_every", "ckpt_every", "keep_checkpoints")


@dataclasses.dataclass
class TrainRun:
    run_dir: pathlib.Path
    output: pathlib.Path  # the MotionAdapter folder / the LoRA folder
    losses: list[float]  # one per step run in this call
    start_step: int
    model: AnimateDiff  # the trained modules (finetune: UNetMotionModel; dreambooth: SD UNet2D + text encoder)


# ------------------------------------------------------------------------------ checkpoints


def encode_state(x: Any, tensors: dict[str, torch.Tensor], path: str = "") -> dict:
    """A state of tensors in (str / int keyed) dicts, lists and plain values -> its JSON form, the
    tensors moved into ``tensors`` under their path."""
    if isinstance(x, torch.Tensor):
        tensors[path] = x.detach().cpu().contiguous()
        return {"tensor": path}
    if isinstance(x, dict):
        if not all(isinstance(k, (str, int)) for k in x):
            raise TypeError(f"checkpoint state at {path or '/'} has keys other than str / int")
        return {"dict": [[k, encode_state(v, tensors, f"{path}/{k}")] for k, v in x.items()]}
    if isinstance(x, (list, tuple)):
        return {"list": [encode_state(v, tensors, f"{path}/{i}") for i, v in enumerate(x)]}
    if x is None or isinstance(x, (bool, int, float, str)):
        return {"value": x}
    raise TypeError(f"checkpoint state holds a {type(x).__name__} at {path or '/'}")


def decode_state(node: Any, tensors: dict[str, torch.Tensor]) -> Any:
    """The inverse of :func:`encode_state`; ValueError on anything else."""
    kind, value = next(iter(node.items())) if isinstance(node, dict) and len(node) == 1 else (None, None)
    if kind == "tensor" and value in tensors:
        return tensors[value]
    if kind == "dict" and isinstance(value, list) and all(isinstance(kv, list) and len(kv) == 2 for kv in value):
        return {k: decode_state(v, tensors) for k, v in value}
    if kind == "list" and isinstance(value, list):
        return [decode_state(v, tensors) for v in value]
    if kind == "value" and (value is None or isinstance(value, (bool, int, float, str))):
        return value
    raise ValueError(f"state.json holds {str(node)[:80]!r}, not a tensor, dict, list or plain value")


class TorchCheckpoints(Checkpoints):
    """``checkpoints/step_XXXXXXX/``: ``state.safetensors`` (every tensor) + ``state.json`` (the rest),
    never a pickle; verified by their checksums; the newest ``keep`` kept."""

    pattern = CKPT_NAME

    def name(self, step: int) -> str:
        return f"step_{step:07d}"

    def write(self, step: int, state: dict) -> None:
        from safetensors.torch import save_file

        tensors: dict[str, torch.Tensor] = {}
        tree = encode_state(state, tensors)
        with atomic_dir(self.folder(step)) as tmp:
            save_file(tensors, tmp / "state.safetensors")
            (tmp / "state.json").write_text(json.dumps(tree))

    def save(self, step: int, state: dict) -> pathlib.Path:
        path = super().save(step, state)
        for old in self.steps()[:-self.keep]:
            shutil.rmtree(self.folder(old))
        return path

    def read(self, step: int, target: Any = None) -> dict:
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        folder = self.folder(step)
        try:
            return decode_state(json.loads((folder / "state.json").read_text()), load_file(folder / "state.safetensors"))
        except SafetensorError as e:
            raise ValueError(str(e)) from e


# ------------------------------------------------------------------------------ run set-up


def _check_common(cfg) -> None:
    if cfg.precision not in PRECISIONS:
        raise ConfigError(f"precision must be one of {list(PRECISIONS)}, got {cfg.precision!r}")
    for key in ("steps", "batch_size", "log_every", "ckpt_every", "keep_checkpoints"):
        if getattr(cfg, key) < 1:
            raise ConfigError(f"{key} must be >= 1, got {getattr(cfg, key)}")


def _open_run(tag: str, cfg) -> tuple[pathlib.Path, int | None]:
    """The run folder (created; the caller holds its lock) and its newest checkpoint that verifies,
    under the resume rule: every field but ``RESUMABLE_CHANGES`` must match the saved config."""
    store = TorchCheckpoints(cfg.out_dir, cfg.keep_checkpoints)
    return store.run_dir, resume(store, cfg, must_match=fields_except(type(cfg), RESUMABLE_CHANGES), tag=tag)


def animatediff_config(cfg: AdaptationRunConfig, run_dir: pathlib.Path) -> AnimateDiffConfig:
    """The trainer's AnimateDiffConfig: ``cfg.animatediff`` in float32 weights (mixed precision is
    autocast), or with ``tiny_model`` and no base a tiny random AnimateDiff built under the run."""
    ad = cfg.animatediff
    if not ad.base:
        if not cfg.tiny_model:
            raise ConfigError("animatediff.base is empty: give the SD 1.5 folder (animatediff.base=PATH, with "
                              "animatediff.motion_adapter=PATH), or tiny_model=true for a tiny random model")
        paths_file = run_dir / "tiny_animatediff.yaml"
        if not paths_file.exists():
            paths_file.write_text(yaml.safe_dump(build_tiny_animatediff(run_dir / "tiny_animatediff")))
        ad = dataclasses.replace(ad, **yaml.safe_load(paths_file.read_text()))
    return dataclasses.replace(ad, dtype="float32")


def _step_rngs(seed: int, step: int) -> tuple[np.random.Generator, torch.Generator]:
    """The host generators of step ``step``: a function of (seed, step) only, so a resumed run draws
    what an uninterrupted one would."""
    rng = np.random.default_rng([seed, step])
    return rng, torch.Generator().manual_seed(int(rng.integers(2**62)))


def autocast_for(device: torch.device, precision: str):
    if precision == "float32":
        return contextlib.nullcontext()
    return torch.autocast(device.type, dtype=DTYPES[precision])


def trainable_parameters(modules: dict[str, torch.nn.Module]) -> dict[str, dict[str, torch.nn.Parameter]]:
    return {m: {n: p for n, p in mod.named_parameters() if p.requires_grad} for m, mod in modules.items()}


# ------------------------------------------------------------------------------ the loop


def train_modules(tag: str, cfg, run_dir: pathlib.Path, latest: int | None, modules: dict[str, torch.nn.Module],
                  loss_at: Callable[[int], torch.Tensor], device: torch.device) -> list[float]:
    """AdamW over the trainable parameters of ``modules`` (clipped; GradScaler for float16), steps
    ``start+1 .. cfg.steps`` of ``loss_at(step)`` under autocast on :func:`a2a_jax.train_loop.train_loop`;
    returns each step's loss."""
    params = trainable_parameters(modules)
    flat = [p for group in params.values() for p in group.values()]
    o = cfg.optim
    opt = torch.optim.AdamW(flat, lr=o.lr, betas=(o.b1, o.b2), eps=o.eps, weight_decay=o.weight_decay)
    scaler = torch.amp.GradScaler(device.type, enabled=cfg.precision == "float16")
    store = TorchCheckpoints(run_dir, cfg.keep_checkpoints)
    start = 0
    if latest is not None:
        state = store.restore(latest, None)
        try:
            for m, mod in modules.items():
                if set(state["trainable"][m]) != set(params[m]):
                    raise ValueError(f"it holds other trainable {m} parameters than this model")
                mod.load_state_dict(state["trainable"][m], strict=False)
            opt.load_state_dict(state["optimizer"])
            scaler.load_state_dict(state["scaler"])
            torch.set_rng_state(state["torch_rng"])
        except (KeyError, TypeError, ValueError, RuntimeError) as e:
            raise CheckpointError(f"checkpoint step {latest} in {store.root} does not fit this run: {e}") from e
        if torch.cuda.is_available() and state.get("cuda_rng"):
            torch.cuda.set_rng_state_all(state["cuda_rng"])
        start = int(state["step"])
    n_params = sum(p.numel() for p in flat)
    print(f"[{tag}] {n_params / 1e6:.3f}M trainable parameters, steps {start + 1}..{cfg.steps}, batch "
          f"{cfg.batch_size}, {cfg.precision} on {device}, out {run_dir}", flush=True)
    log = StepLog(run_dir, latest, tag, total=cfg.steps, every=cfg.log_every, start=start, first="training")

    def step_fn(_, step: int):
        opt.zero_grad(set_to_none=True)
        with autocast_for(device, cfg.precision):
            loss = loss_at(step)
        scaler.scale(loss).backward()
        scaler.unscale_(opt)
        grad_norm = float(torch.nn.utils.clip_grad_norm_(flat, o.grad_clip))
        scaler.step(opt)
        scaler.update()
        return None, {"loss": float(loss.detach()), "grad_norm": grad_norm}

    def save(step: int, _) -> None:
        store.save(step, {
            "step": step,
            "trainable": {m: {n: p.detach().cpu().clone() for n, p in group.items()} for m, group in params.items()},
            "optimizer": opt.state_dict(), "scaler": scaler.state_dict(), "torch_rng": torch.get_rng_state(),
            "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
        })

    train_loop(None, range(start + 1, cfg.steps + 1), step_fn, Hooks(log=log, save=save, ckpt_every=cfg.ckpt_every,
                                                                     close=(log.close,)), store)
    return log.losses


def denoising_loss(model: Callable[..., torch.Tensor], scheduler, x0: torch.Tensor, emb: torch.Tensor,
                   gen: torch.Generator) -> torch.Tensor:
    """ε-prediction MSE: t ~ U{0..T-1}, ε ~ N(0, I) from ``gen`` (host), x_t by the scheduler's
    ``add_noise`` (the AnimateDiff schedule the composer uses), ``model(x_t, t, emb).sample``."""
    B = x0.shape[0]
    t = torch.randint(0, scheduler.config.num_train_timesteps, (B,), generator=gen).to(x0.device)
    noise = torch.randn(x0.shape, generator=gen).to(x0.device)
    eps = model(scheduler.add_noise(x0, noise, t), t, encoder_hidden_states=emb).sample
    return F.mse_loss(eps.float(), noise)


# ------------------------------------------------------------------------------ direct finetuning


def prompt_embeddings(ad: AnimateDiff, prompts: list[str]) -> np.ndarray:
    """float32 (B, 77, D) CLIP embeddings of ``prompts`` (each distinct prompt encoded once)."""
    unique = sorted(set(prompts))
    emb = encode_prompts(ad, unique, negative_prompt="")[0].float().cpu().numpy()
    return emb[[unique.index(p) for p in prompts]]


def finetune_clips(cfg: FinetuneConfig, ad: AnimateDiff, cache: pathlib.Path):
    """The latent cache at ``cache`` (built from ``cfg.data.demos`` with the AnimateDiff VAE and
    prompts when missing), checked against the clip length and the text encoder."""
    from a2a_jax.planning.codec import animatediff_codec, latent_cache_from_demos

    d = cfg.data
    if cache.exists():
        print(f"[finetune] latent cache {cache}", flush=True)
        clips = load_latent_cache(cache)
    else:
        print(f"[finetune] encoding {d.clips} clips of 1 + {d.frames} frames from {d.demos} into {cache}", flush=True)
        clips = latent_cache_from_demos(
            d.demos, animatediff_codec(ad), frames=d.frames, clips=d.clips, text_len=0, text_dim=0,
            tasks=d.tasks or None, seed=d.seed, batch=d.encode_batch, success_only=d.success_only,
            prompt_key="animatediff", text_fn=lambda prompts: prompt_embeddings(ad, prompts))
        save_latent_cache(cache, clips)
    want_text = (ad.tokenizer.model_max_length, ad.text_encoder.config.hidden_size)
    if clips.latents.shape[1] != 1 + d.frames or clips.latents.shape[-1] != 4 or clips.text.shape[1:] != want_text:
        raise LatentCacheError(
            f"latent cache {cache} holds latents {clips.latents.shape} and text_emb {clips.text.shape}; finetuning needs "
            f"(N, {1 + d.frames}, h, w, 4) and (N, {want_text[0]}, {want_text[1]}) (AnimateDiff's CLIP); delete it "
            "to rebuild it from the demos")
    return clips


def motion_adapter_config(unet) -> dict:
    """Every MotionAdapter field of a UNetMotionModel's config (diffusers' ``save_motion_modules``
    drops the transformer-layer counts and the mid-block layers)."""
    c = unet.config
    if c.in_channels != 4:
        raise ValueError(f"UNet has {c.in_channels} input channels (a PIA-style conv_in); only 4 are supported")
    return dict(
        block_out_channels=tuple(c.block_out_channels), motion_layers_per_block=c.layers_per_block,
        motion_transformer_layers_per_block=c.temporal_transformer_layers_per_block,
        motion_mid_block_layers_per_block=c.mid_block_layers,
        motion_transformer_layers_per_mid_block=c.temporal_transformer_layers_per_mid_block,
        motion_num_attention_heads=c.motion_num_attention_heads, motion_norm_num_groups=c.norm_num_groups,
        motion_max_seq_length=c.motion_max_seq_length, use_motion_mid_block=c.use_motion_mid_block,
    )


def source_adapter_config(folder: str) -> dict:
    """The MotionAdapter init fields stored in ``folder``/config.json."""
    from diffusers import MotionAdapter

    stored = MotionAdapter.load_config(folder)
    init = set(inspect.signature(MotionAdapter.__init__).parameters) - {"self"}
    return {k: v for k, v in stored.items() if k in init}


def save_motion_adapter(unet, folder: pathlib.Path, config: dict | None = None) -> pathlib.Path:
    """The motion modules of ``unet`` as a MotionAdapter folder (atomically). ``config``: the adapter
    fields (those of the adapter it started from); None derives every field from ``unet``."""
    from diffusers import MotionAdapter

    adapter = MotionAdapter(**(config if config is not None else motion_adapter_config(unet)))
    motion = {k: v for k, v in unet.state_dict().items() if "motion_modules" in k}
    adapter.load_state_dict(motion, strict=True)
    with atomic_dir(folder) as tmp:
        adapter.save_pretrained(tmp)
    return pathlib.Path(folder)


def finetune(cfg: FinetuneConfig) -> TrainRun:
    """Direct finetuning of AnimateDiff's motion modules (see :mod:`ports.adaptation_config`)."""
    _check_common(cfg)
    with output_lock(cfg.out_dir):
        return _finetune(cfg)


def _finetune(cfg: FinetuneConfig) -> TrainRun:
    from a2a_jax.data.loaders import Demos

    if not 0.0 <= cfg.text_drop_prob < 1.0:
        raise ConfigError(f"text_drop_prob must be in [0, 1), got {cfg.text_drop_prob}")
    run_dir, latest = _open_run("finetune", cfg)
    cache = pathlib.Path(cfg.data.cache) if cfg.data.cache else run_dir / "latents.npz"
    if not cache.exists():
        Demos(cfg.data.demos)  # a missing or incomplete dataset fails here, before the model loads
    ad_cfg = animatediff_config(cfg, run_dir)
    if ad_cfg.lcm_lora or ad_cfg.dreambooth:
        raise ConfigError("finetuning trains the plain motion modules: drop animatediff.lcm_lora / "
                          f"animatediff.dreambooth (got {ad_cfg.lcm_lora!r}, {ad_cfg.dreambooth!r})")
    ad = load_animatediff(dataclasses.replace(ad_cfg, controlnet=""))  # SparseCtrl is not trained here
    unet = ad.pipeline.unet
    unet.freeze_unet2d_params()
    trainable = [n for n, p in unet.named_parameters() if p.requires_grad]
    motion = [n for n, _ in unet.named_parameters() if "motion_modules" in n.split(".")]
    if not motion or trainable != motion:
        raise RuntimeError(f"freeze_unet2d_params left {len(trainable)} trainable tensors, the motion modules have "
                           f"{len(motion)}; first differing: {sorted(set(trainable) ^ set(motion))[:3]}")
    unet.train()
    if cfg.gradient_checkpointing:
        unet.enable_gradient_checkpointing()
    clips = finetune_clips(cfg, ad, cache)
    latents = torch.from_numpy(clips.latents).permute(0, 4, 1, 2, 3).contiguous().to(ad.device)  # (N, 4, 1+F, h, w)
    text = torch.from_numpy(clips.text).to(ad.device)  # (N, 77, D)
    null = encode_prompts(ad, [""], negative_prompt="")[0].float()  # (1, 77, D): the dropped-text condition
    frames = latents.shape[2]

    def loss_at(step: int) -> torch.Tensor:
        rng, gen = _step_rngs(cfg.seed, step)
        idx = torch.from_numpy(rng.integers(0, len(latents), cfg.batch_size)).to(ad.device)
        keep = torch.from_numpy(rng.random(cfg.batch_size) >= cfg.text_drop_prob).to(ad.device)
        emb = torch.where(keep[:, None, None], text[idx], null).repeat_interleave(frames, dim=0)
        return denoising_loss(ad.unet, ad.scheduler, latents[idx], emb, gen)

    losses = train_modules("finetune", cfg, run_dir, latest, {"unet": unet}, loss_at, ad.device)
    source = source_adapter_config(ad.cfg.motion_adapter) if ad.cfg.motion_adapter else None
    output = save_motion_adapter(unet, run_dir / "motion_adapter", source)
    unet.eval()
    print(f"[finetune] motion adapter: {output} (AnimateDiffConfig motion_adapter={output}, mode finetune)", flush=True)
    return TrainRun(run_dir, output, losses, latest or 0, ad)


# ------------------------------------------------------------------------------ DreamBooth LoRA


def save_dreambooth_lora(sd: AnimateDiff, folder: pathlib.Path) -> pathlib.Path:
    """The LoRA of ``sd.unet`` (and of ``sd.text_encoder`` if it has one) in diffusers' LoRA format
    with the LoraConfigs as metadata (rank and alpha reload as trained), atomically."""
    from diffusers import StableDiffusionPipeline
    from diffusers.utils import convert_state_dict_to_diffusers
    from peft.tuners.tuners_utils import BaseTunerLayer
    from peft.utils import get_peft_model_state_dict

    parts = {"unet": sd.unet}
    if getattr(sd.text_encoder, "peft_config", None):
        parts["text_encoder"] = sd.text_encoder
    kw: dict[str, Any] = {}
    for name, module in parts.items():
        layers = get_peft_model_state_dict(module, save_embedding_layers=False)
        kw[f"{name}_lora_layers"] = convert_state_dict_to_diffusers(layers)
        # the exact module paths (not suffixes like "to_q"): loaded into AnimateDiff's UNetMotionModel,
        # whose spatial layers keep the SD paths, the LoRA then lands on those and not on the motion modules
        targets = sorted(n for n, m in module.named_modules() if isinstance(m, BaseTunerLayer))
        kw[f"{name}_lora_adapter_metadata"] = {**module.peft_config["default"].to_dict(), "target_modules": targets}
    with atomic_dir(folder) as tmp:
        StableDiffusionPipeline.save_lora_weights(tmp, **kw)
    return pathlib.Path(folder)


def dreambooth(cfg: DreamBoothConfig) -> TrainRun:
    """DreamBooth LoRA on the SD 1.5 UNet and CLIP text encoder (see :mod:`ports.adaptation_config`)."""
    _check_common(cfg)
    with output_lock(cfg.out_dir):
        return _dreambooth(cfg)


def _dreambooth(cfg: DreamBoothConfig) -> TrainRun:
    from peft import LoraConfig

    from a2a_jax.data.loaders import Demos, dreambooth_stills

    run_dir, latest = _open_run("dreambooth", cfg)
    d = cfg.data
    stills = dreambooth_stills(Demos(d.demos).episodes(d.tasks or None), d.stills, d.seed, d.min_gap)
    prompt = cfg.identifier or stills["prompt"]
    sd = load_stable_diffusion(dataclasses.replace(animatediff_config(cfg, run_dir), dreambooth="", lcm_lora=""))
    latents = jax_to_torch(encode_frames(sd, stills["images"][:, None]))[:, 0].permute(0, 3, 1, 2).contiguous()
    latents = latents.to(sd.device)  # (N, 4, h, w) posterior means, encoded once
    lo = cfg.lora
    sd.unet.add_adapter(LoraConfig(r=lo.rank, lora_alpha=lo.alpha, target_modules=list(lo.unet_targets),
                                   lora_dropout=lo.dropout, init_lora_weights="gaussian"))
    modules = {"unet": sd.unet}
    if lo.train_text_encoder:
        sd.text_encoder.add_adapter(LoraConfig(r=lo.text_rank, lora_alpha=lo.text_alpha,
                                               target_modules=list(lo.text_targets), lora_dropout=lo.dropout,
                                               init_lora_weights="gaussian"))
        modules["text_encoder"] = sd.text_encoder
    trainable = [f"{m}.{n}" for m, group in trainable_parameters(modules).items() for n in group]
    if not trainable or any("lora_" not in n for n in trainable):
        raise RuntimeError(f"DreamBooth must train LoRA parameters only; trainable: {trainable[:5]}")
    for module in modules.values():
        module.train()
    if cfg.gradient_checkpointing:
        sd.unet.enable_gradient_checkpointing()
    ids = sd.tokenizer([prompt], padding="max_length", max_length=sd.tokenizer.model_max_length, truncation=True,
                       return_tensors="pt").input_ids.to(sd.device)
    print(f"[dreambooth] {len(latents)} stills of {sorted(set(stills['episode'].tolist()))} episodes, prompt {prompt!r}",
          flush=True)

    def loss_at(step: int) -> torch.Tensor:
        rng, gen = _step_rngs(cfg.seed, step)
        idx = torch.from_numpy(rng.integers(0, len(latents), cfg.batch_size)).to(sd.device)
        emb = sd.text_encoder(ids.expand(cfg.batch_size, -1))[0]
        return denoising_loss(sd.unet, sd.scheduler, latents[idx], emb, gen)

    losses = train_modules("dreambooth", cfg, run_dir, latest, modules, loss_at, sd.device)
    output = save_dreambooth_lora(sd, run_dir / "lora")
    for module in modules.values():
        module.eval()
    print(f"[dreambooth] LoRA: {output} (AnimateDiffConfig dreambooth={output}, mode dreambooth; prompt {prompt!r})",
          flush=True)
    return TrainRun(run_dir, output, losses, latest or 0, sd)
