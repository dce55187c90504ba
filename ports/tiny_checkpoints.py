"""Tiny random checkpoints written from configs, loadable exactly as the real ones (tests, CPU
smoke runs; nothing is downloaded), and the offline CLIP tokenizer they use.

* :func:`build_tiny_animatediff`: one SD-1.5-layout folder (+ MotionAdapter, optional SparseCtrl
  and a peft LCM LoRA), or one assembled AnimateDiffPipeline folder.
* :func:`build_paper_checkpoints`: the public layout of ``a2a_jax.pretrained`` under a root, every
  folder named and filled as its public repository (same subfolders and file names): two SD
  bases (``stable-diffusion-v1-5``, ``epiCRealism``), ``animatediff-motion-adapter-v1-5-3``,
  ``animatediff-sparsectrl-rgb``, ``animatediff-motion-lora-v1-5-3`` (AnimateDiff v3's domain
  adapter: a LoRA on the spatial attention projections, ``diffusion_pytorch_model.safetensors``
  with keys ``unet.<module>.processor.to_q_lora.down.weight`` / ``.up.weight``,
  :func:`motion_lora_keys`) and ``AnimateLCM`` (a MotionAdapter plus
  ``AnimateLCM_sd15_t2v_lora.safetensors`` in kohya's format over attention projections and ResNet
  convolutions: ``lora_unet_<module>.lora_down.weight``, ``.lora_up.weight``, ``.alpha``,
  :func:`kohya_lora_keys`). Returns the ``AnimateDiffConfig`` fields of both stacks.
"""

from __future__ import annotations

import dataclasses
import gzip
import importlib.util
import json
import os
import pathlib

import torch

from a2a_jax.pretrained import ANIMATEDIFF, ANIMATELCM, AnimateDiffConfig

PATH_FIELDS = ("base", "motion_adapter", "controlnet", "motion_lora", "lcm_lora")


def _clip_bpe() -> tuple[dict[str, int], list[tuple[str, str]]]:
    """CLIP's BPE vocabulary and merges from the open-clip-torch wheel (``pip install --no-deps
    open-clip-torch``; the package is located, not imported)."""
    spec = importlib.util.find_spec("open_clip")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("the CLIP BPE vocabulary comes from open-clip-torch: pip install --no-deps open-clip-torch")
    bpe = pathlib.Path(spec.submodule_search_locations[0]) / "bpe_simple_vocab_16e6.txt.gz"
    lines = gzip.open(bpe, "rt", encoding="utf-8").read().split("\n")
    merges = [tuple(line.split()) for line in lines[1 : 49152 - 256 - 2 + 1]]
    # GPT-2 byte <-> unicode table: printable latin-1 bytes map to themselves, the rest to 256 + n.
    printable = list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) + list(range(ord("®"), ord("ÿ") + 1))
    rest = [b for b in range(256) if b not in printable]
    byte_chars = [chr(b) for b in printable] + [chr(256 + n) for n in range(len(rest))]
    tokens = byte_chars + [c + "</w>" for c in byte_chars] + ["".join(m) for m in merges]
    tokens += ["<|startoftext|>", "<|endoftext|>"]
    return {tok: i for i, tok in enumerate(tokens)}, merges


def clip_bpe_tokenizer(model_max_length: int = 77):
    """The real CLIP tokenizer, built offline (:func:`_clip_bpe`)."""
    from transformers import CLIPTokenizer

    vocab, merges = _clip_bpe()
    return CLIPTokenizer(vocab=vocab, merges=merges, model_max_length=model_max_length)


def _write_public_tokenizer(folder: pathlib.Path) -> None:
    """The tokenizer files as SD 1.5's repository publishes them: vocab.json, merges.txt,
    special_tokens_map.json, tokenizer_config.json (no tokenizer.json)."""
    vocab, merges = _clip_bpe()
    (folder / "vocab.json").write_text(json.dumps(vocab, ensure_ascii=False))
    (folder / "merges.txt").write_text("#version: 0.2\n" + "\n".join(" ".join(m) for m in merges) + "\n")
    special = {"bos_token": "<|startoftext|>", "eos_token": "<|endoftext|>", "pad_token": "<|endoftext|>",
               "unk_token": "<|endoftext|>"}
    (folder / "special_tokens_map.json").write_text(json.dumps(special))
    (folder / "tokenizer.json").unlink()


def _randomise_zero_init(module: torch.nn.Module, generator: torch.Generator, std: float = 0.05) -> None:
    """ControlNet output convolutions start at zero (no effect); give tiny test models an effect."""
    with torch.no_grad():
        for p in module.parameters():
            if not p.any():
                p.copy_(torch.randn(p.shape, generator=generator) * std)


SIZES = ("tiny", "paper")

# The public repositories' own configs (size="paper"): SD 1.5's UNet, VAE and CLIP ViT-L/14 text
# encoder, and the motion adapters (v1-5-2 keeps a motion mid block, v1-5-3 has none).
SD15_UNET = dict(
    sample_size=64, in_channels=4, out_channels=4, layers_per_block=2, block_out_channels=(320, 640, 1280, 1280),
    down_block_types=("CrossAttnDownBlock2D",) * 3 + ("DownBlock2D",),
    up_block_types=("UpBlock2D",) + ("CrossAttnUpBlock2D",) * 3,
    cross_attention_dim=768, attention_head_dim=8, norm_num_groups=32,
)
SD15_VAE = dict(
    in_channels=3, out_channels=3, block_out_channels=(128, 256, 512, 512), down_block_types=("DownEncoderBlock2D",) * 4,
    up_block_types=("UpDecoderBlock2D",) * 4, layers_per_block=2, latent_channels=4, norm_num_groups=32, sample_size=512,
)
CLIP_L14_TEXT = dict(hidden_size=768, intermediate_size=3072, num_hidden_layers=12, num_attention_heads=12,
                     max_position_embeddings=77, vocab_size=49408, hidden_act="quick_gelu", projection_dim=768)
ADAPTER_V152 = dict(
    block_out_channels=(320, 640, 1280, 1280), motion_layers_per_block=2, motion_mid_block_layers_per_block=1,
    motion_num_attention_heads=8, motion_norm_num_groups=32, motion_max_seq_length=32, use_motion_mid_block=True,
)
ADAPTER_V153 = {**ADAPTER_V152, "use_motion_mid_block": False}
MOTION_LORA_RANK = {"tiny": 4, "paper": 128}  # animatediff-motion-lora-v1-5-3: rank 128
LCM_LORA_RANK = {"tiny": 4, "paper": 64}


@dataclasses.dataclass
class _ModelParts:
    unet: object
    adapter: object
    vae: object
    text: object
    scheduler: object
    tokenizer: object
    unet_kw: dict


def _model_parts(seed: int, channels: tuple[int, int], adapter: dict | None, vae_factor: int, size: str = "tiny") -> _ModelParts:
    """UNet2D (block channels ``channels``), MotionAdapter, VAE (downsampling ``vae_factor``), a 2-layer
    CLIP text model of width 32 with the real tokenizer, and SD 1.5's own DDIM scheduler config.
    ``size="paper"``: SD 1.5's UNet, VAE (factor 8) and CLIP ViT-L/14 text encoder at their
    published configs with the motion adapter ``adapter`` (random weights; ``channels`` and
    ``vae_factor`` unused), built on the default torch device."""
    from diffusers import AutoencoderKL, DDIMScheduler, MotionAdapter, UNet2DConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel

    torch.manual_seed(seed)
    scheduler = DDIMScheduler(beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear", clip_sample=False,
                              set_alpha_to_one=False, steps_offset=1)  # SD 1.5's own scheduler config
    if size == "paper":
        unet_kw = {k: SD15_UNET[k] for k in ("block_out_channels", "layers_per_block", "cross_attention_dim",
                                            "attention_head_dim", "norm_num_groups")}
        return _ModelParts(UNet2DConditionModel(**SD15_UNET), MotionAdapter(**(adapter or ADAPTER_V153)),
                          AutoencoderKL(**SD15_VAE), CLIPTextModel(CLIPTextConfig(**CLIP_L14_TEXT)), scheduler,
                          clip_bpe_tokenizer(), unet_kw)
    width = 32
    unet_kw = dict(block_out_channels=channels, layers_per_block=2, cross_attention_dim=width, attention_head_dim=8,
                   norm_num_groups=32)
    unet = UNet2DConditionModel(sample_size=8, down_block_types=("CrossAttnDownBlock2D", "DownBlock2D"),
                                up_block_types=("UpBlock2D", "CrossAttnUpBlock2D"), **unet_kw)
    motion = MotionAdapter(**{**dict(block_out_channels=channels, motion_layers_per_block=2, motion_num_attention_heads=4,
                                     motion_norm_num_groups=32, motion_max_seq_length=32), **(adapter or {})})
    vae_blocks = {2: 2, 4: 3, 8: 4}.get(vae_factor)
    if vae_blocks is None:
        raise ValueError(f"vae_factor must be 2, 4 or 8, got {vae_factor}")
    vae = AutoencoderKL(block_out_channels=(32, 64, 64, 64)[:vae_blocks], down_block_types=("DownEncoderBlock2D",) * vae_blocks,
                        up_block_types=("UpDecoderBlock2D",) * vae_blocks, latent_channels=4, norm_num_groups=32,
                        sample_size=16)
    text = CLIPTextModel(CLIPTextConfig(hidden_size=width, intermediate_size=64, num_hidden_layers=2,
                                        num_attention_heads=4, vocab_size=49408, max_position_embeddings=77))
    return _ModelParts(unet, motion, vae, text, scheduler, clip_bpe_tokenizer(), unet_kw)


def _half(*modules) -> None:
    """Paper-size weights are written from the CPU in float16 (half the bytes; the loaders cast to
    their dtype), wherever they were built."""
    for m in modules:
        m.to("cpu", torch.float16)


def _save_sd(parts: _ModelParts, folder: pathlib.Path) -> str:
    from diffusers import StableDiffusionPipeline

    StableDiffusionPipeline(vae=parts.vae, text_encoder=parts.text, tokenizer=parts.tokenizer, unet=parts.unet,
                            scheduler=parts.scheduler, safety_checker=None, feature_extractor=None,
                            requires_safety_checker=False).save_pretrained(folder)
    return str(folder)


def _save_sparsectrl(parts: _ModelParts, folder: pathlib.Path, generator: torch.Generator) -> str:
    """SparseCtrl RGB (VAE latents + mask in, the simplified condition embedding) over ``parts``' UNet widths."""
    from diffusers import SparseControlNetModel

    paper = parts.unet_kw["block_out_channels"] == SD15_UNET["block_out_channels"]
    blocks = ("CrossAttnDownBlockMotion",) * 3 + ("DownBlockMotion",) if paper else ("CrossAttnDownBlockMotion", "DownBlockMotion")
    net = SparseControlNetModel(down_block_types=blocks, conditioning_channels=4, use_simplified_condition_embedding=True,
                                motion_num_attention_heads=8 if paper else 4, **parts.unet_kw)
    _randomise_zero_init(net, generator, std=0.005 if paper else 0.05)
    if paper:
        _half(net)
    net.save_pretrained(folder)
    return str(folder)


def _spatial_lora(unet, generator: torch.Generator, rank: int = 4, std: float = 0.1,
                  convs: bool = False) -> dict[str, tuple]:
    """``module name -> (down, up)`` for the attention projections of the spatial transformer blocks
    (``...attentions.N...to_q/to_k/to_v/to_out.0``: down (rank, in), up (out, rank)) and, with
    ``convs``, the ResNet convolutions (``...resnets.N.conv1/conv2``: down (rank, in, k, k), up
    (out, rank, 1, 1))."""
    out = {}
    for name, module in unet.named_modules():
        if ".attentions." in name and name.endswith((".to_q", ".to_k", ".to_v", ".to_out.0")):
            out[name] = (torch.randn(rank, module.in_features, generator=generator) * std,
                         torch.randn(module.out_features, rank, generator=generator) * std)
        elif convs and ".resnets." in name and name.endswith((".conv1", ".conv2")):
            out[name] = (torch.randn(rank, module.in_channels, *module.kernel_size, generator=generator) * std,
                         torch.randn(module.out_channels, rank, 1, 1, generator=generator) * std)
    return out


def motion_lora_keys(name: str) -> tuple[str, str]:
    """(down, up) keys of ``animatediff-motion-lora-v1-5-3``'s file for UNet module ``name``: the v3
    domain adapter's attention-processor keys (``...attn1.processor.to_q_lora.down.weight``,
    ``to_out.0`` spelled ``to_out_lora``) behind ``unet.``, as diffusers' conversion script writes them."""
    module, proj = name.removesuffix(".0").rsplit(".", 1)
    stem = f"unet.{module}.processor.{proj}_lora"
    return f"{stem}.down.weight", f"{stem}.up.weight"


def kohya_lora_keys(name: str) -> tuple[str, str, str]:
    """(down, up, alpha) keys of a kohya / webui LoRA (``AnimateLCM_sd15_t2v_lora.safetensors``, read
    by AnimateLCM's own ``convert_lcm_lora``) for UNet module ``name``."""
    stem = "lora_unet_" + name.replace(".", "_")
    return f"{stem}.lora_down.weight", f"{stem}.lora_up.weight", f"{stem}.alpha"


def build_tiny_animatediff(
    folder: str | os.PathLike, *, assembled: bool = False, controlnet: bool = False, lcm_lora: bool = False,
    seed: int = 0, channels: tuple[int, int] = (32, 64), adapter: dict | None = None, vae_factor: int = 2,
) -> dict[str, str]:
    """Writes a tiny SD-1.5-layout checkpoint (+ MotionAdapter, optional SparseCtrl and LoRA) with
    ``save_pretrained``; returns the AnimateDiffConfig path fields that point at it (``""`` for parts
    not built, so the paper stack's defaults do not leak in).

    UNet2D block channels (32, 64) + MotionAdapter -> a 1.77M-parameter UNetMotionModel; the VAE
    downsamples by ``vae_factor`` (2, 4 or 8; SD's is 8: 64 px frames -> 8x8 latents, cheap enough
    for CPU planning); CLIP text 2 layers of width 32 with the real CLIP tokenizer.
    ``assembled=True`` writes one AnimateDiffPipeline folder (unet/ is a UNetMotionModel).
    ``adapter``: MotionAdapter config overrides (e.g. ``motion_transformer_layers_per_block``).
    """
    from diffusers import AnimateDiffPipeline, UNetMotionModel

    root = pathlib.Path(folder)
    gen = torch.Generator().manual_seed(seed)
    parts = _model_parts(seed, channels, adapter, vae_factor)
    paths = dict.fromkeys(PATH_FIELDS, "")
    if assembled:
        paths["base"] = str(root / "pipeline")
        AnimateDiffPipeline(vae=parts.vae, text_encoder=parts.text, tokenizer=parts.tokenizer, unet=parts.unet,
                            motion_adapter=parts.adapter, scheduler=parts.scheduler).save_pretrained(paths["base"])
    else:
        paths["base"] = _save_sd(parts, root / "sd15")
        paths["motion_adapter"] = str(root / "motion_adapter")
        parts.adapter.save_pretrained(paths["motion_adapter"])
    if controlnet:
        paths["controlnet"] = _save_sparsectrl(parts, root / "sparsectrl", gen)
    if lcm_lora:
        from peft import LoraConfig
        from peft.utils import get_peft_model_state_dict

        motion = UNetMotionModel.from_unet2d(parts.unet, parts.adapter)
        motion.add_adapter(LoraConfig(r=4, lora_alpha=4, init_lora_weights=False,
                                      target_modules=["to_q", "to_k", "to_v", "to_out.0"]))
        paths["lcm_lora"] = str(root / "lcm_lora" / "lcm_lora.safetensors")
        AnimateDiffPipeline.save_lora_weights(root / "lcm_lora", unet_lora_layers=get_peft_model_state_dict(motion),
                                              weight_name="lcm_lora.safetensors")
    return paths


def _relocate(cfg: AnimateDiffConfig, root: pathlib.Path) -> dict[str, str]:
    """A stack's path fields with ``checkpoints/`` replaced by ``root``, and its scheduler."""
    from a2a_jax.pretrained import CHECKPOINT_ROOT

    paths = {f: (str(root / getattr(cfg, f).removeprefix(CHECKPOINT_ROOT + "/")) if getattr(cfg, f) else "")
             for f in PATH_FIELDS}
    return {**paths, "scheduler": cfg.scheduler}


def build_paper_checkpoints(root: str | os.PathLike, *, seed: int = 0, vae_factor: int = 2,
                            size: str = "tiny") -> dict[str, dict[str, str]]:
    """Writes random stand-ins of every public checkpoint of both stacks under ``root`` in the public
    layout (module docstring); returns ``{"animatediff": fields, "animatelcm": fields}``: each
    stack's AnimateDiffConfig path fields pointing into ``root``, and its scheduler.

    ``size="tiny"``: CPU-sized models (UNet channels (32, 64), VAE factor ``vae_factor``, rank-4
    LoRAs). ``size="paper"``: the published configs (SD 1.5 UNet / VAE / CLIP ViT-L/14, motion
    adapter v1-5-3, SparseCtrl RGB, the motion LoRA at rank 128, AnimateLCM's adapter and a rank-64
    LoRA), weights in float16, built on the default torch device (``with torch.device("cuda"):``
    builds them on a GPU in seconds)."""
    from safetensors.torch import save_file

    if size not in SIZES:
        raise ValueError(f"size must be one of {SIZES}, got {size!r}")
    paper = size == "paper"
    root = pathlib.Path(root)
    gen = torch.Generator().manual_seed(seed)
    lora_std = 0.01 if paper else 0.1
    sd = _model_parts(seed, (32, 64), ADAPTER_V153 if paper else None, vae_factor, size)
    if paper:
        _half(sd.unet, sd.adapter, sd.vae, sd.text)
    _save_sd(sd, root / "stable-diffusion-v1-5")
    _write_public_tokenizer(root / "stable-diffusion-v1-5" / "tokenizer")
    sd.adapter.save_pretrained(root / "animatediff-motion-adapter-v1-5-3")
    _save_sparsectrl(sd, root / "animatediff-sparsectrl-rgb", gen)
    motion_lora = {}
    for name, (down, up) in _spatial_lora(sd.unet, gen, MOTION_LORA_RANK[size], lora_std).items():
        motion_lora.update(zip(motion_lora_keys(name), (down.contiguous(), up.contiguous())))
    (root / "animatediff-motion-lora-v1-5-3").mkdir(parents=True, exist_ok=True)
    save_file(motion_lora, root / "animatediff-motion-lora-v1-5-3" / "diffusion_pytorch_model.safetensors")
    del sd

    lcm = _model_parts(seed + 1, (32, 64), ADAPTER_V152 if paper else None, vae_factor, size)  # epiCRealism: another SD 1.5 finetune
    if paper:
        _half(lcm.unet, lcm.adapter, lcm.vae, lcm.text)
    _save_sd(lcm, root / "epiCRealism")
    _write_public_tokenizer(root / "epiCRealism" / "tokenizer")
    lcm.adapter.save_pretrained(root / "AnimateLCM")
    kohya = {}
    for name, (down, up) in _spatial_lora(lcm.unet, gen, LCM_LORA_RANK[size], lora_std, convs=True).items():
        kohya.update(zip(kohya_lora_keys(name), (down.contiguous(), up.contiguous(), torch.tensor(float(down.shape[0])))))
    save_file(kohya, root / "AnimateLCM" / "AnimateLCM_sd15_t2v_lora.safetensors")
    return {"animatediff": _relocate(ANIMATEDIFF, root), "animatelcm": _relocate(ANIMATELCM, root)}
