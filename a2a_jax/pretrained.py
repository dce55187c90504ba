"""The large pretrained video models as data: ``AnimateDiffConfig`` (what to load, torch-free), the
paper's two stacks, and where every public checkpoint goes.

Checkpoint layout: ``checkpoints/<public repository name>``, each folder as its repository is
published (diffusers layout), so a downloaded repository goes in whole:

=================================  ===============================================  ==============
folder                             public repository                                used by
=================================  ===============================================  ==============
stable-diffusion-v1-5              sd-legacy/stable-diffusion-v1-5                  AnimateDiff
animatediff-motion-adapter-v1-5-3  guoyww/animatediff-motion-adapter-v1-5-3         AnimateDiff
animatediff-sparsectrl-rgb         guoyww/animatediff-sparsectrl-rgb                both stacks
animatediff-motion-lora-v1-5-3     guoyww/animatediff-motion-lora-v1-5-3            AnimateDiff
epiCRealism                        emilianJR/epiCRealism                            AnimateLCM
AnimateLCM                         wangfuyun/AnimateLCM (adapter + LCM LoRA file)   AnimateLCM
=================================  ===============================================  ==============

The stacks are the official code's (brown-palm/adapt2act ``src/utils.py``):

* AnimateDiff (``ANIMATEDIFF``, the defaults of ``AnimateDiffConfig``): SD 1.5 + motion adapter
  v1-5-3 + SparseCtrl RGB (frame 0 conditioned on the observation) + the motion LoRA v1-5-3
  (``load_lora_weights(..., adapter_name="motion_lora")``), DDIM with linear betas.
* AnimateLCM (``ANIMATELCM``): epiCRealism + the AnimateLCM motion adapter + SparseCtrl RGB + the
  LoRA ``AnimateLCM_sd15_t2v_lora.safetensors`` at 0.8, ``LCMScheduler`` with linear betas (no motion LoRA).
"""

from __future__ import annotations

import dataclasses

CHECKPOINT_ROOT = "checkpoints"
NEGATIVE_PROMPT = "bad quality, worse quality"


def checkpoint(name: str) -> str:
    """``checkpoints/<name>``: where the public repository (or file inside one) ``name`` goes."""
    return f"{CHECKPOINT_ROOT}/{name}"


@dataclasses.dataclass(frozen=True)
class AnimateDiffConfig:
    """What ``ports.animatediff.load_animatediff`` loads (defaults: the paper's AnimateDiff stack).
    Empty strings switch a part off."""

    base: str = checkpoint("stable-diffusion-v1-5")  # SD 1.5 folder, or an assembled AnimateDiffPipeline folder
    motion_adapter: str = checkpoint("animatediff-motion-adapter-v1-5-3")  # "" when base/unet is a UNetMotionModel
    controlnet: str = checkpoint("animatediff-sparsectrl-rgb")  # SparseCtrl RGB folder; "" for none
    controlnet_scale: float = 1.0  # SparseCtrl conditioning scale
    motion_lora: str = checkpoint("animatediff-motion-lora-v1-5-3")  # LoRA folder or file, adapter "motion_lora"
    motion_lora_scale: float = 1.0  # weight of the motion LoRA
    lcm_lora: str = ""  # AnimateLCM LoRA file or folder; "" for none
    lcm_lora_scale: float = 0.8  # weight of the LCM LoRA (official 0.8)
    dreambooth: str = ""  # DreamBooth LoRA folder (a2a dreambooth: unet + text encoder); "" for none
    dreambooth_scale: float = 1.0  # weight of the DreamBooth LoRA, merged into the UNet and text encoder
    scheduler: str = "ddim"  # ddim | lcm
    beta_schedule: str = "linear"  # official override of SD 1.5's scaled_linear
    variant: str = ""  # weight file variant, e.g. "fp16" (diffusion_pytorch_model.fp16.safetensors)
    dtype: str = "float16"  # weight dtype: float16 | bfloat16 | float32
    device: str = "auto"  # auto (cuda if available) | cpu | cuda | cuda:N
    num_frames: int = 9  # frames of x_t (conditioning frame first when a controlnet is used)
    latent_size: int = 64  # h = w of the latents; frames are resized (bilinear) to latent_size x VAE factor
    posterior: str = "sample"  # VAE encoding: "sample" (official encode_imgs) or "mean"
    negative_prompt: str = NEGATIVE_PROMPT  # the unconditional prompt of classifier-free guidance
    vae_chunk: int = 16  # frames per VAE call
    channels_last: bool = False  # UNet in torch's channels_last memory format
    compile_mode: str = ""  # "" (eager) or a torch.compile mode, e.g. "max-autotune"
    cuda_graphs: bool = False  # replay the batched UNet call as a CUDA graph (one capture per shape)

    @classmethod
    def from_name(cls, name: str) -> AnimateDiffConfig:
        """A large model named by one string (:func:`resolve_large`): what the config loader makes of
        a string given for a field of this type."""
        return resolve_large(name)


ANIMATEDIFF = AnimateDiffConfig()
ANIMATELCM = AnimateDiffConfig(
    base=checkpoint("epiCRealism"), motion_adapter=checkpoint("AnimateLCM"), motion_lora="",
    lcm_lora=checkpoint("AnimateLCM/AnimateLCM_sd15_t2v_lora.safetensors"), scheduler="lcm",
)
STACKS = {"animatediff": ANIMATEDIFF, "animatelcm": ANIMATELCM}

PATH_FIELDS = ("base", "motion_adapter", "controlnet", "motion_lora", "lcm_lora", "dreambooth")


def is_config_name(large: str) -> bool:
    """Whether ``large`` names a shipped config (``paper/large/finetuned``: configs/paper/large/finetuned.yaml)."""
    from a2a_jax.config import CONFIG_DIR

    return bool(large) and (CONFIG_DIR / f"{large}.yaml").is_file()


def resolve_large(large: str) -> AnimateDiffConfig:
    """The one way to name a large model by a string (eval-plan / fvd ``methods[].large``, and any
    AnimateDiffConfig field given a string: ``reward.large``, ``animatediff``, ``data.animatediff``):
    a stack name (``animatediff`` | ``animatelcm``), a shipped config's name (``paper/large/finetuned``)
    or a YAML file of AnimateDiffConfig fields over the AnimateDiff stack (e.g. ``motion_adapter:
    runs/finetune/motion_adapter``), or an assembled AnimateDiffPipeline folder (nothing else loaded).
    Unknown keys in a named file are refused here (ConfigError)."""
    if large in STACKS:
        return STACKS[large]
    if large.endswith((".yaml", ".yml")) or is_config_name(large):
        from a2a_jax.config import load_config

        return load_config(AnimateDiffConfig, large)
    return AnimateDiffConfig(base=large, motion_adapter="", controlnet="", motion_lora="")


def with_overrides(cfg: AnimateDiffConfig, overrides: dict) -> AnimateDiffConfig:
    """``cfg`` with the fields ``overrides`` gives (eval-plan / fvd ``large_overrides``, e.g.
    ``{latent_size: 8, dtype: float32}`` for a CPU dry run); unknown keys and wrong types are
    refused (ConfigError)."""
    from a2a_jax.config import from_dict

    return from_dict(AnimateDiffConfig, overrides, base=cfg)


def check_overrides(overrides: dict) -> None:
    """Refuses (ConfigError) ``overrides`` that are not AnimateDiffConfig fields of the right types."""
    with_overrides(ANIMATEDIFF, overrides)


def check_large_name(large: str) -> None:
    """Refuses (ConfigError) a shipped config or an existing YAML file named as a large model whose
    keys are not AnimateDiffConfig's; a name of files not yet there is checked when a verb validates."""
    import pathlib

    if is_config_name(large) or (large.endswith((".yaml", ".yml")) and pathlib.Path(large).is_file()):
        resolve_large(large)


def missing_parts(cfg: AnimateDiffConfig) -> list[str]:
    """``"<field> <path>"`` for every path field of ``cfg`` that names nothing on disk."""
    import pathlib

    return [f"{f} {getattr(cfg, f)}" for f in PATH_FIELDS if getattr(cfg, f) and not pathlib.Path(getattr(cfg, f)).exists()]
