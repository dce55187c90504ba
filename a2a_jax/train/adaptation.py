"""Adapting AnimateDiff itself (paper §3.1.1–3.1.2): ``a2a finetune`` and ``a2a dreambooth``.

Configs and CLI glue only; the torch trainers live in :mod:`ports.adaptation` (imported lazily,
so this module loads without torch).

* **Direct finetuning** (``FinetuneConfig``, configs/finetune.yaml): only the motion modules of
  AnimateDiff's UNet train (diffusers' ``freeze_unet2d_params``), ε-prediction MSE on the
  AnimateDiff schedule, with the text replaced by the empty prompt with probability
  ``text_drop_prob`` (classifier-free guidance), on 9-frame clips (1 conditioning + 8 future frames)
  of the demos. VAE latents + CLIP text embeddings are encoded once into a latent cache
  (:mod:`a2a_jax.train.indomain` format). AdamW lr 1e-4, betas (0.9, 0.999), weight decay 1e-2,
  gradient clipping 1.0: AnimateDiff's motion-module training setup, which the paper follows.
  Output: ``<out_dir>/motion_adapter``, a MotionAdapter folder: load it with
  ``AnimateDiffConfig(base=<SD 1.5>, motion_adapter=<out_dir>/motion_adapter)``, mode ``finetune``.
* **Subject customization** (``DreamBoothConfig``, configs/dreambooth.yaml): DreamBooth LoRA
  (peft) on the SD 1.5 UNet and the CLIP text encoder, trained on ``stills`` still frames of one
  environment with its identifier prompt ("a [D] robot arm", configs/prompts.yaml); no
  prior-preservation loss. LoRA rank 8 / alpha 32 on to_q, to_v (UNet) and q_proj, v_proj (text),
  lr 1e-4, 800 steps: the peft DreamBooth-LoRA example the official code builds on. Output:
  ``<out_dir>/lora`` (diffusers LoRA format with its LoraConfig metadata): load it with
  ``AnimateDiffConfig(..., dreambooth=<out_dir>/lora)``, mode ``dreambooth``.

Both write ``config.yaml``, ``metrics.csv`` / ``metrics.jsonl`` (step, loss, grad_norm,
steps_per_s), and ``checkpoints/step_XXXXXXX/state.pt`` (trainable parameters, AdamW and
grad-scaler state, step, torch RNG state) written to a temporary folder and renamed when complete.
``resume=true`` continues from the newest checkpoint and gives the same result as an
uninterrupted run: the batch, timesteps, noise and text dropout of step s are drawn from
generators seeded by (seed, s). A non-finite loss raises ``FloatingPointError`` naming the step.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

from a2a_jax.config import load_cli_config

PRECISIONS = ("float32", "bfloat16", "float16")  # autocast dtype; parameters stay float32


@dataclasses.dataclass(frozen=True)
class AdamWConfig:
    lr: float = 1e-4
    b1: float = 0.9
    b2: float = 0.999
    eps: float = 1e-8
    weight_decay: float = 1e-2
    grad_clip: float = 1.0


@dataclasses.dataclass(frozen=True)
class ClipDataConfig:
    demos: str = "outputs/demos/expert"  # a2a collect dataset (read only when the cache is missing)
    cache: str = ""  # latent cache (.npz); "" -> <out_dir>/latents.npz, built from the demos once
    clips: int = 1024  # clips encoded into the cache
    frames: int = 8  # future frames per clip (the clip has 1 + frames)
    tasks: tuple[str, ...] = ()  # () = every task of the dataset
    success_only: bool = True
    encode_batch: int = 16  # clips per VAE call while building the cache
    seed: int = 0  # clip sampling


@dataclasses.dataclass(frozen=True)
class StillsDataConfig:
    demos: str = "outputs/demos/expert"
    tasks: tuple[str, ...] = ()  # () = every task of the dataset; all must share one identifier
    stills: int = 20
    min_gap: int = 10  # frames between two stills of one episode
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class LoraConfig:
    rank: int = 8
    alpha: float = 32.0
    unet_targets: tuple[str, ...] = ("to_q", "to_v")
    train_text_encoder: bool = True
    text_rank: int = 8
    text_alpha: float = 32.0
    text_targets: tuple[str, ...] = ("q_proj", "v_proj")
    dropout: float = 0.0


@dataclasses.dataclass(frozen=True)
class FinetuneConfig:
    animatediff: dict = dataclasses.field(default_factory=dict)  # ports.animatediff.AnimateDiffConfig fields
    tiny_model: bool = False  # animatediff.base empty: build a tiny random AnimateDiff under out_dir (CPU smoke)
    data: ClipDataConfig = ClipDataConfig()
    optim: AdamWConfig = AdamWConfig()
    steps: int = 2000
    batch_size: int = 4
    text_drop_prob: float = 0.1
    precision: str = "float16"
    gradient_checkpointing: bool = False
    seed: int = 0
    out_dir: str = "runs/finetune"
    resume: bool = False
    log_every: int = 10
    ckpt_every: int = 200
    keep_checkpoints: int = 2


@dataclasses.dataclass(frozen=True)
class DreamBoothConfig:
    animatediff: dict = dataclasses.field(default_factory=dict)  # AnimateDiffConfig fields; only base is used
    tiny_model: bool = False
    data: StillsDataConfig = StillsDataConfig()
    identifier: str = ""  # "" -> the environment's DreamBooth prompt from the dataset (configs/prompts.yaml)
    lora: LoraConfig = LoraConfig()
    optim: AdamWConfig = AdamWConfig()
    steps: int = 800
    batch_size: int = 1
    precision: str = "float16"
    gradient_checkpointing: bool = False
    seed: int = 0
    out_dir: str = "runs/dreambooth"
    resume: bool = False
    log_every: int = 10
    ckpt_every: int = 200
    keep_checkpoints: int = 2


def cli_finetune(overrides: Sequence[str]) -> int:
    """``a2a finetune [config=NAME_OR_PATH] [key=value ...]`` (default config: finetune)."""
    from ports.adaptation import finetune

    finetune(load_cli_config(FinetuneConfig, "finetune", overrides))
    return 0


def cli_dreambooth(overrides: Sequence[str]) -> int:
    """``a2a dreambooth [config=NAME_OR_PATH] [key=value ...]`` (default config: dreambooth)."""
    from ports.adaptation import dreambooth

    dreambooth(load_cli_config(DreamBoothConfig, "dreambooth", overrides))
    return 0
