"""AnimateDiff / AnimateLCM (torch, diffusers) as a frozen ScoreModel for a2a_jax, over DLPack.

Loading (``load_animatediff(AnimateDiffConfig)``), from local folders in diffusers layout only:

* ``base``: a Stable Diffusion 1.5 folder (``unet/`` a UNet2DConditionModel, ``vae/``,
  ``text_encoder/``, ``tokenizer/``, ``scheduler/``) plus ``motion_adapter``: a MotionAdapter
  folder (e.g. animatediff-motion-adapter-v1-5-3, or AnimateLCM's adapter); or ``base`` an
  assembled AnimateDiffPipeline folder whose ``unet/`` is already a UNetMotionModel
  (``motion_adapter=""``).
* ``motion_lora``: the AnimateDiff v3 motion LoRA (animatediff-motion-lora-v1-5-3: a folder holding
  one ``.safetensors`` file, or the file), loaded as the official code does,
  ``load_lora_weights(..., adapter_name="motion_lora")``, at ``motion_lora_scale``.
* AnimateLCM: ``scheduler="lcm"`` (LCMScheduler from the base scheduler config) and ``lcm_lora``:
  a LoRA ``.safetensors`` file (or a folder holding ``pytorch_lora_weights.safetensors``) loaded
  with diffusers' ``load_lora_weights`` at ``lcm_lora_scale`` (0.8, as the official code).
* ``dreambooth``: a DreamBooth LoRA folder written by ``a2a dreambooth`` (diffusers LoRA format,
  SD UNet + CLIP text encoder; composition mode ``dreambooth``), at ``dreambooth_scale``; a
  directly finetuned motion module (mode ``finetune``) is just another ``motion_adapter`` folder.
* ``controlnet``: optional SparseCtrl RGB ControlNet folder; frame 0 is conditioned on the
  observation's VAE latent (the RGB variant's "simplified condition embedding").
* The scheduler follows the official code: the base folder's scheduler config with
  ``beta_schedule="linear"`` (0.00085 -> 0.012), ``clip_sample=False``,
  ``timestep_spacing="linspace"``, ``steps_offset=1``; ``schedule_from_scheduler`` turns it into
  our ``NoiseSchedule`` so the composer can compare it with the in-domain model's.
* A missing folder or file raises FileNotFoundError listing every missing piece.

``AnimateDiffConfig`` lives in :mod:`a2a_jax.pretrained` (torch-free; its defaults are the paper's
AnimateDiff stack under ``checkpoints/``). The same loader serves the trainers (``AnimateDiff``
holds every component); :mod:`ports.tiny_checkpoints` writes tiny models that load through exactly
this path (tests, CPU smoke runs).

Frames into the VAE (``encode_frames``), as the official ``encode_imgs``: resized bilinearly to
``latent_size`` x the VAE factor (512 px for 64² latents; humanoid renders 480 px) and encoded to
a posterior sample (``posterior="sample"``; each frame's noise seeded by its pixels' CRC32, so
sharded, resumed and repeated runs draw the same noise) or the posterior mean (``"mean"``).

Shapes at the boundary: JAX latents channels-last (B, F, h, w, 4), scaled by the VAE's
``scaling_factor``; torch latents (B, 4, F, h, w) (UNetMotionModel's layout); the text
embeddings are repeated per frame, (2B·F, 77, D), ``[cond; uncond]``, as UNetMotionModel wants.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import json
import pathlib
import zlib
from typing import Any

import jax
import numpy as np
import torch

from a2a_jax.composition import ScoreModel
from a2a_jax.diffusion.schedule import NoiseSchedule, make_schedule
from a2a_jax.errors import MissingFileError
from a2a_jax.pretrained import AnimateDiffConfig
from a2a_jax.weights import Required, base_required, flat_required, unmet
from ports.dlpack import jax_to_torch, torch_device, torch_to_jax

DTYPES = {"float16": torch.float16, "bfloat16": torch.bfloat16, "float32": torch.float32}
SCHEDULERS = ("ddim", "lcm")


@dataclasses.dataclass(eq=False)
class AnimateDiff:
    """Loaded components (torch modules in eval mode, gradients off) and their schedule."""

    cfg: AnimateDiffConfig
    tokenizer: Any
    text_encoder: Any
    vae: Any
    unet: Any  # UNetMotionModel (maybe torch.compile'd)
    scheduler: Any
    controlnet: Any | None
    pipeline: Any  # the diffusers pipeline over the same modules (LoRA loading, reference calls)
    schedule: NoiseSchedule
    device: torch.device
    dtype: torch.dtype

    @property
    def vae_scale_factor(self) -> int:
        return 2 ** (len(self.vae.config.block_out_channels) - 1)


# --------------------------------------------------------------------------- folder checks

def check_folder(folder: str, what: str, required: Required) -> pathlib.Path:
    """Raises MissingFileError naming the folder and every missing or unusable file (the file rule
    of :func:`a2a_jax.weights.unmet`, the one ``a2a weights`` reports by)."""
    if not folder:
        raise MissingFileError(f"no {what} folder given")
    path = pathlib.Path(folder).expanduser()
    if not path.is_dir():
        raise MissingFileError(f"{what} folder {str(path)!r} does not exist")
    missing = unmet(path, required)
    if missing:
        raise MissingFileError(f"{what} folder {str(path)!r} is incomplete; missing: {'; '.join(missing)}")
    return path


# --------------------------------------------------------------------------- schedule as data

def schedule_from_scheduler(scheduler) -> NoiseSchedule:
    """A diffusers scheduler's training noise schedule as our NoiseSchedule (refuses what we can't express)."""
    c = scheduler.config
    if c.get("trained_betas") is not None:
        raise ValueError("scheduler uses trained_betas; only linear / scaled_linear schedules can be composed")
    if c.get("rescale_betas_zero_snr", False):
        raise ValueError("scheduler rescales betas to zero terminal SNR; not supported by the composer")
    sched = make_schedule(c["beta_start"], c["beta_end"], c["num_train_timesteps"], c["beta_schedule"])
    theirs = scheduler.alphas_cumprod.double().numpy()
    gap = float(np.abs(np.asarray(sched.alphas_cumprod, np.float64) - theirs).max())
    if gap > 1e-6:
        raise ValueError(f"scheduler's alphas_cumprod differ from the {c['beta_schedule']!r} schedule by {gap:.2e}")
    return sched


def _make_scheduler(base: pathlib.Path, cfg: AnimateDiffConfig):
    from diffusers import DDIMScheduler, LCMScheduler

    if cfg.scheduler not in SCHEDULERS:
        raise ValueError(f"unknown scheduler {cfg.scheduler!r}; expected one of {SCHEDULERS}")
    config = DDIMScheduler.load_config(base / "scheduler")
    if cfg.scheduler == "lcm":
        return LCMScheduler.from_config(config, beta_schedule=cfg.beta_schedule)
    return DDIMScheduler.from_config(
        config, beta_schedule=cfg.beta_schedule, clip_sample=False, timestep_spacing="linspace", steps_offset=1
    )


# --------------------------------------------------------------------------- loading

def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def load_animatediff(cfg: AnimateDiffConfig) -> AnimateDiff:
    """Loads every component from local folders (see the module docstring)."""
    from diffusers import (
        AnimateDiffPipeline,
        AnimateDiffSparseControlNetPipeline,
        MotionAdapter,
        SparseControlNetModel,
        UNet2DConditionModel,
        UNetMotionModel,
    )

    if cfg.dtype not in DTYPES:
        raise ValueError(f"unknown dtype {cfg.dtype!r}; expected one of {tuple(DTYPES)}")
    dtype, device = DTYPES[cfg.dtype], _device(cfg.device)
    variant = cfg.variant or None
    base = check_folder(cfg.base, "AnimateDiff base (SD 1.5 or AnimateDiffPipeline)", base_required(cfg.variant))
    unet_class = json.loads((base / "unet" / "config.json").read_text()).get("_class_name")
    kw = dict(torch_dtype=dtype, variant=variant)
    if cfg.motion_adapter:
        if unet_class != "UNet2DConditionModel":
            raise ValueError(f"{base / 'unet'} is a {unet_class}; a motion adapter needs a UNet2DConditionModel base")
        adapter_dir = check_folder(cfg.motion_adapter, "MotionAdapter", flat_required(cfg.variant))
        unet2d = UNet2DConditionModel.from_pretrained(base, subfolder="unet", **kw)
        adapter = MotionAdapter.from_pretrained(adapter_dir, **kw)
        unet = UNetMotionModel.from_unet2d(unet2d, adapter).to(dtype)
    elif unet_class == "UNetMotionModel":
        unet = UNetMotionModel.from_pretrained(base, subfolder="unet", **kw)
    else:
        raise MissingFileError(
            f"{base / 'unet'} is a {unet_class} without motion modules; give motion_adapter=<MotionAdapter folder>"
        )
    controlnet = None
    if cfg.controlnet:
        controlnet_dir = check_folder(cfg.controlnet, "SparseCtrl ControlNet", flat_required(cfg.variant))
        controlnet = SparseControlNetModel.from_pretrained(controlnet_dir, **kw)
        if not controlnet.config.use_simplified_condition_embedding:
            raise ValueError(f"{controlnet_dir} is not an RGB SparseCtrl (no simplified condition embedding)")
    parts = dict(**_sd_parts(base, cfg, kw), unet=unet, motion_adapter=None)
    if controlnet is not None:
        pipeline = AnimateDiffSparseControlNetPipeline(**parts, controlnet=controlnet)
    else:
        pipeline = AnimateDiffPipeline(**parts)
    _finish_pipeline(pipeline, cfg, device, controlnet)
    unet = pipeline.unet
    if cfg.channels_last:
        unet.to(memory_format=torch.channels_last)
    if cfg.compile_mode:
        unet = torch.compile(unet, mode=cfg.compile_mode)
    return AnimateDiff(
        cfg=cfg, tokenizer=pipeline.tokenizer, text_encoder=pipeline.text_encoder, vae=pipeline.vae, unet=unet,
        scheduler=pipeline.scheduler, controlnet=controlnet, pipeline=pipeline,
        schedule=schedule_from_scheduler(pipeline.scheduler), device=device, dtype=dtype,
    )


def _sd_parts(base: pathlib.Path, cfg: AnimateDiffConfig, kw: dict) -> dict:
    """VAE, CLIP text encoder, tokenizer and scheduler of a checked base folder."""
    from diffusers import AutoencoderKL
    from transformers import CLIPTextModel, CLIPTokenizer

    return dict(
        vae=AutoencoderKL.from_pretrained(base, subfolder="vae", **kw),
        text_encoder=CLIPTextModel.from_pretrained(base, subfolder="text_encoder", **kw),
        tokenizer=CLIPTokenizer.from_pretrained(base, subfolder="tokenizer"),
        scheduler=_make_scheduler(base, cfg),
    )


def _finish_pipeline(pipeline, cfg: AnimateDiffConfig, device: torch.device, controlnet=None) -> None:
    """LoRAs (LCM, DreamBooth) at their scales, device, eval mode with gradients off, SDPA attention."""
    from diffusers.models.attention_processor import AttnProcessor2_0

    loras = [(cfg.motion_lora, "motion_lora", cfg.motion_lora_scale, "motion LoRA"),
             (cfg.lcm_lora, "lcm-lora", cfg.lcm_lora_scale, "LCM LoRA"),
             (cfg.dreambooth, "dreambooth", cfg.dreambooth_scale, "DreamBooth LoRA")]
    active = [(name, scale) for path, name, scale, _ in loras if path]
    for path, name, _, what in loras:
        if path:
            _load_lora(pipeline, path, name, what)
    if active:
        pipeline.set_adapters([n for n, _ in active], [s for _, s in active])
    pipeline.to(device)
    for module in (pipeline.unet, pipeline.vae, pipeline.text_encoder, controlnet):
        if module is not None:
            module.eval().requires_grad_(False)
    pipeline.unet.set_attn_processor(AttnProcessor2_0())


def _load_lora(pipeline, lora: str, adapter_name: str, what: str) -> None:
    """Loads a LoRA file in any format diffusers reads, or a folder holding one ``.safetensors`` file
    (``pytorch_lora_weights.safetensors`` first, as diffusers' own folders)."""
    path = pathlib.Path(lora).expanduser()
    if path.is_dir():
        files = sorted(path.glob("*.safetensors"), key=lambda f: f.name != "pytorch_lora_weights.safetensors")
        if not files:
            raise FileNotFoundError(f"{what} folder {str(path)!r} holds no .safetensors file")
        folder, weight_name = path, files[0].name
    else:
        folder, weight_name = path.parent, path.name
    if not (folder / weight_name).is_file():
        raise MissingFileError(f"{what} weights {str(folder / weight_name)!r} do not exist")
    if importlib.util.find_spec("peft") is None:
        raise ImportError("loading a LoRA needs peft: pip install peft")
    pipeline.load_lora_weights(str(folder), weight_name=weight_name, adapter_name=adapter_name)


def replica_devices(mesh, device: str = "auto") -> list[torch.device]:
    """The torch device of the replica serving each local JAX device of ``mesh``: that device's
    own (``ports.dlpack.torch_device``: ``cuda:<id>`` for GPU i, ``cpu`` for every CPU device)
    when ``device`` is "auto", else ``device`` for all."""
    from a2a_jax.parallel import local_devices

    return [torch_device(d) if device == "auto" else torch.device(device) for d in local_devices(mesh)]


def load_animatediff_replicas(cfg: AnimateDiffConfig, mesh) -> list[AnimateDiff]:
    """One model per local device of ``mesh`` (for ``a2a_jax.composition.sharded_score_model``),
    on :func:`replica_devices`; devices mapped to the same torch device share one load."""
    devices = replica_devices(mesh, cfg.device)
    loaded = {d: load_animatediff(dataclasses.replace(cfg, device=str(d))) for d in dict.fromkeys(devices)}
    return [loaded[d] for d in devices]


def load_stable_diffusion(cfg: AnimateDiffConfig) -> AnimateDiff:
    """The SD 1.5 base of ``cfg`` alone (no motion modules, no controlnet): ``unet`` is its
    UNet2DConditionModel and ``pipeline`` a StableDiffusionPipeline over the same modules, so
    ``encode_frames`` / ``encode_prompts`` work on it; a DreamBooth LoRA (``cfg.dreambooth``) is
    loaded at ``cfg.dreambooth_scale``. Used by the DreamBooth trainer; refuses an assembled
    AnimateDiffPipeline folder (its UNet already carries motion modules)."""
    from diffusers import StableDiffusionPipeline, UNet2DConditionModel

    if cfg.dtype not in DTYPES:
        raise ValueError(f"unknown dtype {cfg.dtype!r}; expected one of {tuple(DTYPES)}")
    dtype, device = DTYPES[cfg.dtype], _device(cfg.device)
    base = check_folder(cfg.base, "Stable Diffusion 1.5 base", base_required(cfg.variant))
    unet_class = json.loads((base / "unet" / "config.json").read_text()).get("_class_name")
    if unet_class != "UNet2DConditionModel":
        raise ValueError(f"{base / 'unet'} is a {unet_class}; a Stable Diffusion base needs a UNet2DConditionModel")
    kw = dict(torch_dtype=dtype, variant=cfg.variant or None)
    unet = UNet2DConditionModel.from_pretrained(base, subfolder="unet", **kw)
    pipeline = StableDiffusionPipeline(**_sd_parts(base, cfg, kw), unet=unet, safety_checker=None,
                                       feature_extractor=None, requires_safety_checker=False)
    _finish_pipeline(pipeline, dataclasses.replace(cfg, lcm_lora="", motion_lora=""), device)
    return AnimateDiff(
        cfg=cfg, tokenizer=pipeline.tokenizer, text_encoder=pipeline.text_encoder, vae=pipeline.vae,
        unet=pipeline.unet, scheduler=pipeline.scheduler, controlnet=None, pipeline=pipeline,
        schedule=schedule_from_scheduler(pipeline.scheduler), device=device, dtype=dtype,
    )


# --------------------------------------------------------------------------- text and VAE

@torch.no_grad()
def encode_prompts(ad: AnimateDiff, prompts: list[str], negative_prompt: str | None = None):
    """CLIP text embeddings ``(cond, uncond)``, each torch (B, 77, D); uncond = the negative prompt."""
    negative = ad.cfg.negative_prompt if negative_prompt is None else negative_prompt

    def embed(texts):
        ids = ad.tokenizer(
            texts, padding="max_length", max_length=ad.tokenizer.model_max_length, truncation=True,
            return_tensors="pt",
        ).input_ids
        return ad.text_encoder(ids.to(ad.device))[0].to(ad.dtype)

    return embed(list(prompts)), embed([negative] * len(prompts))


@torch.no_grad()
def animatediff_cond(ad: AnimateDiff, prompts: list[str], control_latents: jax.Array | None = None,
                     negative_prompt: str | None = None) -> dict:
    """``cond["large"]`` for the ScoreModel: per-frame text embeddings (2B·F, 77, D) ``[cond; uncond]``
    and, with a controlnet, the SparseCtrl inputs built from ``control_latents`` (B, h, w, 4) at frame 0."""
    cond, uncond = encode_prompts(ad, prompts, negative_prompt)
    F = ad.cfg.num_frames
    out = {"embeds": torch.cat([cond, uncond]).repeat_interleave(F, dim=0)}
    if control_latents is not None:
        if ad.controlnet is None:
            raise ValueError("control_latents given but no controlnet was loaded (AnimateDiffConfig.controlnet)")
        B = len(prompts)
        lat = jax_to_torch(control_latents).to(ad.device, ad.dtype).permute(0, 3, 1, 2)  # (B, 4, h, w)
        if lat.shape[0] != B:
            raise ValueError(f"control_latents has batch {lat.shape[0]}, prompts {B}")
        control = torch.zeros((2 * B, 4, F) + tuple(lat.shape[2:]), dtype=ad.dtype, device=ad.device)
        mask = torch.zeros((2 * B, 1, F) + tuple(lat.shape[2:]), dtype=ad.dtype, device=ad.device)
        control[:, :, 0] = torch.cat([lat, lat])
        mask[:, :, 0] = 1
        out.update(control=control, control_mask=mask)
    elif ad.controlnet is not None:
        raise ValueError("a controlnet is loaded: pass control_latents (the observation's latent, (B, h, w, 4))")
    return out


POSTERIORS = ("sample", "mean")


def frame_noise(frames: torch.Tensor, shape: tuple[int, ...], seed: int = 0) -> torch.Tensor:
    """Posterior-sample noise for uint8 frames (N, H, W, 3): N(0, I) of ``shape`` (C, h, w) per frame,
    seeded by the frame's CRC32 (xor ``seed``): the same frame always draws the same noise."""
    host = frames.cpu().numpy()
    return torch.stack([torch.randn(shape, generator=torch.Generator().manual_seed(zlib.crc32(f.tobytes()) ^ seed))
                        for f in host])


@torch.no_grad()
def encode_frames(ad: AnimateDiff, frames, *, posterior: str | None = None, seed: int = 0) -> jax.Array:
    """uint8 frames (B, F, H, W, 3) -> scaled VAE latents (B, F, n, n, 4) float32 JAX, n = ``cfg.latent_size``.

    Frames of another size are first resized bilinearly to n x the VAE factor (the official
    ``encode_imgs``: 512 px). ``posterior`` (default ``cfg.posterior``): ``"sample"`` draws from the
    posterior with :func:`frame_noise`, ``"mean"`` takes its mean.
    """
    posterior = ad.cfg.posterior if posterior is None else posterior
    if posterior not in POSTERIORS:
        raise ValueError(f"unknown posterior {posterior!r}; expected one of {POSTERIORS}")
    x = jax_to_torch(frames) if isinstance(frames, jax.Array) else torch.as_tensor(np.asarray(frames))
    if x.dtype != torch.uint8 or x.ndim != 5 or x.shape[-1] != 3:
        raise ValueError(f"frames must be uint8 (B, F, H, W, 3), got {x.dtype} {tuple(x.shape)}")
    B, F, H, W, _ = x.shape
    n, s = ad.cfg.latent_size, ad.vae_scale_factor
    flat = x.reshape(B * F, H, W, 3)
    img = flat.to(ad.device).permute(0, 3, 1, 2).to(torch.float32) / 255.0
    if (H, W) != (n * s, n * s):
        img = torch.nn.functional.interpolate(img, (n * s, n * s), mode="bilinear", align_corners=False)
    img = (img * 2.0 - 1.0).to(ad.dtype)
    out = []
    for i, chunk in enumerate(img.split(ad.cfg.vae_chunk)):
        dist = ad.vae.encode(chunk).latent_dist
        if posterior == "mean":
            out.append(dist.mean)
        else:
            rows = flat[i * ad.cfg.vae_chunk: i * ad.cfg.vae_chunk + len(chunk)]
            noise = frame_noise(rows, tuple(dist.mean.shape[1:]), seed).to(dist.mean.device, dist.mean.dtype)
            out.append(dist.mean + dist.std * noise)
    z = torch.cat(out) * ad.vae.config.scaling_factor
    z = z.reshape(B, F, 4, n, n).permute(0, 1, 3, 4, 2).to(torch.float32, memory_format=torch.contiguous_format)
    return torch_to_jax(z)


@torch.no_grad()
def decode_latents(ad: AnimateDiff, latents: jax.Array) -> jax.Array:
    """Scaled latents (B, F, h, w, 4) -> uint8 frames (B, F, h·s, w·s, 3) JAX."""
    if latents.ndim != 5 or latents.shape[-1] != 4:
        raise ValueError(f"latents must be (B, F, h, w, 4), got {tuple(latents.shape)}")
    B, F, h, w, _ = latents.shape
    z = jax_to_torch(latents.astype(jax.numpy.float32)).to(ad.device)
    z = z.reshape(B * F, h, w, 4).permute(0, 3, 1, 2).to(ad.dtype) / ad.vae.config.scaling_factor
    imgs = torch.cat([ad.vae.decode(c).sample for c in z.split(ad.cfg.vae_chunk)])
    imgs = ((imgs.float() + 1.0) * 127.5).round().clamp(0, 255).to(torch.uint8)
    imgs = imgs.permute(0, 2, 3, 1).reshape(B, F, imgs.shape[2], imgs.shape[3], 3).contiguous()
    return torch_to_jax(imgs)


# --------------------------------------------------------------------------- the score model

def unet_pair(ad: AnimateDiff, x: torch.Tensor, t: torch.Tensor, cond: dict) -> torch.Tensor:
    """One batched UNet (+ SparseCtrl) call: x (B, 4, F, h, w), t (B,) -> ε (2B, 4, F, h, w), [cond; uncond]."""
    B, _, F = x.shape[:3]
    embeds = cond["embeds"]
    if embeds.shape[0] != 2 * B * F:
        raise ValueError(
            f"cond['embeds'] has {embeds.shape[0]} rows; x_t (B={B}, F={F}) needs 2·B·F = {2 * B * F} "
            "(build it with animatediff_cond for the same batch and num_frames)"
        )
    x2, t2 = torch.cat([x, x]), torch.cat([t, t])
    extra = {}
    if "control" in cond:
        down, mid = ad.controlnet(
            x2, t2, encoder_hidden_states=embeds, controlnet_cond=cond["control"],
            conditioning_mask=cond["control_mask"], conditioning_scale=ad.cfg.controlnet_scale,
            guess_mode=False, return_dict=False,
        )
        extra = dict(down_block_additional_residuals=down, mid_block_additional_residual=mid)
    return ad.unet(x2, t2, encoder_hidden_states=embeds, **extra).sample


class CudaGraphed:
    """``fn(*tensors) -> tensor`` replayed as a CUDA graph: the first call per input signature
    (shapes, dtypes) warms up on a side stream and captures; later calls copy the inputs into the
    captured buffers and replay. The returned tensor is the graph's output buffer, overwritten by
    the next replay of that signature: consume (copy) it first."""

    def __init__(self, fn):
        self.fn, self.graphs = fn, {}

    def __call__(self, *args: torch.Tensor) -> torch.Tensor:
        key = tuple((tuple(a.shape), a.dtype) for a in args)
        if key not in self.graphs:
            static = [a.clone() for a in args]
            side = torch.cuda.Stream()
            side.wait_stream(torch.cuda.current_stream())
            with torch.cuda.stream(side):
                for _ in range(3):
                    self.fn(*static)
            torch.cuda.current_stream().wait_stream(side)
            graph = torch.cuda.CUDAGraph()
            with torch.cuda.graph(graph):
                out = self.fn(*static)
            self.graphs[key] = (graph, static, out)
        graph, static, out = self.graphs[key]
        for dst, src in zip(static, args):
            dst.copy_(src)
        graph.replay()
        return out


_COND_KEYS = ("embeds", "control", "control_mask")


def animatediff_score_model(ad: AnimateDiff, name: str = "animatediff") -> ScoreModel:
    """The frozen torch model as a ScoreModel (``jittable=False``); ``cond`` from ``animatediff_cond``.

    With ``cfg.cuda_graphs`` the batched UNet (+ SparseCtrl) call is replayed as a CUDA graph.
    """

    def call(x, t, *cond_values):
        return unet_pair(ad, x, t, dict(zip(_COND_KEYS, cond_values)))

    graphed = CudaGraphed(call) if ad.cfg.cuda_graphs else None

    @torch.no_grad()
    def pair_fn(x_t: jax.Array, t: jax.Array, cond: dict):
        with torch.cuda.device(ad.device) if ad.device.type == "cuda" else contextlib.nullcontext():  # graphs, streams
            x = jax_to_torch(x_t).to(ad.device).permute(0, 4, 1, 2, 3).to(ad.dtype).contiguous()  # (B, 4, F, h, w)
            tt = jax_to_torch(t.astype(jax.numpy.int32)).to(ad.device)
            if graphed is not None:
                eps = graphed(x, tt, *(cond[k] for k in _COND_KEYS if k in cond))
            else:
                eps = unet_pair(ad, x, tt, cond)
            eps = eps.permute(0, 2, 3, 4, 1).to(torch.float32, memory_format=torch.contiguous_format)
            eps_c, eps_u = eps.chunk(2)
            return torch_to_jax(eps_c), torch_to_jax(eps_u)

    return ScoreModel(
        name=name, schedule=ad.schedule, num_frames=ad.cfg.num_frames,
        latent_hw=(ad.cfg.latent_size, ad.cfg.latent_size), pair_fn=pair_fn, jittable=False,
    )
