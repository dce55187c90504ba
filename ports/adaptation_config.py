"""The configs of adapting AnimateDiff itself (paper §3.1.1–3.1.2): ``a2a finetune`` and
``a2a dreambooth``. Their one owner, imported by the torch trainers (:mod:`ports.adaptation`) and the
CLI; no torch here.

* **Direct finetuning** (``FinetuneConfig``, configs/finetune.yaml): only the motion modules of
  AnimateDiff's UNet train (diffusers' ``freeze_unet2d_params``), ε-prediction MSE on the
  AnimateDiff schedule, with the text replaced by the empty prompt with probability
  ``text_drop_prob`` (classifier-free guidance), on 9-frame clips (1 conditioning + 8 future frames)
  of the demos. VAE latents + CLIP text embeddings are encoded once into a latent cache
  (:mod:`a2a_jax.data.latents` format). AdamW lr 1e-4, betas (0.9, 0.999), weight decay 1e-2,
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
steps_per_s), and ``checkpoints/step_XXXXXXX/`` (``state.safetensors`` + ``state.json``, no pickle:
trainable parameters, AdamW and grad-scaler state, step, torch RNG state) written to a temporary
folder, renamed when complete, then verified by ``checksums.json``.
``resume=true`` continues from the newest checkpoint that verifies and gives the same result as an
uninterrupted run: the batch, timesteps, noise and text dropout of step s are drawn from
generators seeded by (seed, s). A non-finite loss stops the run naming the step and the last good
checkpoint. The output folder is locked for the run (:mod:`a2a_jax.run_folder`).
"""

from __future__ import annotations

import dataclasses

from a2a_jax.config import setting
from a2a_jax.pretrained import AnimateDiffConfig

PRECISIONS = ("float32", "bfloat16", "float16")  # autocast dtype; parameters stay float32


@dataclasses.dataclass(frozen=True)
class AdamWConfig:
    lr: float = setting(1e-4, min=0)  # AdamW learning rate
    b1: float = setting(0.9, min=0, max=1)  # AdamW beta1
    b2: float = setting(0.999, min=0, max=1)  # AdamW beta2
    eps: float = setting(1e-8, min=0)  # AdamW epsilon
    weight_decay: float = setting(1e-2, min=0)  # decoupled weight decay
    grad_clip: float = setting(1.0, min=0)  # gradient-norm clip (0: none)


@dataclasses.dataclass(frozen=True)
class ClipDataConfig:
    demos: str = "outputs/demos/expert"  # a2a collect dataset (read only when the cache is missing)
    cache: str = ""  # latent cache (.npz); "" -> <out_dir>/latents.npz, built from the demos once
    clips: int = setting(1024, min=1)  # clips encoded into the cache
    frames: int = setting(8, min=1)  # future frames per clip (the clip has 1 + frames)
    tasks: tuple[str, ...] = ()  # () = every task of the dataset
    success_only: bool = True  # only episodes that succeeded
    encode_batch: int = setting(16, min=1)  # clips per VAE call while building the cache
    seed: int = 0  # clip sampling


@dataclasses.dataclass(frozen=True)
class StillsDataConfig:
    demos: str = "outputs/demos/expert"  # a2a collect dataset the stills come from
    tasks: tuple[str, ...] = ()  # () = every task of the dataset; all must share one identifier
    stills: int = setting(20, min=1)  # training images
    min_gap: int = setting(10, min=0)  # frames between two stills of one episode
    seed: int = 0  # still sampling


@dataclasses.dataclass(frozen=True)
class LoraConfig:
    rank: int = setting(8, min=1)  # UNet LoRA rank
    alpha: float = setting(32.0, min=0)  # UNet LoRA alpha (scale alpha / rank)
    unet_targets: tuple[str, ...] = ("to_q", "to_v")  # UNet attention projections given a LoRA
    train_text_encoder: bool = True  # also train a LoRA on the CLIP text encoder
    text_rank: int = setting(8, min=1)  # text-encoder LoRA rank
    text_alpha: float = setting(32.0, min=0)  # text-encoder LoRA alpha
    text_targets: tuple[str, ...] = ("q_proj", "v_proj")  # text-encoder projections given a LoRA
    dropout: float = setting(0.0, min=0, max=1)  # LoRA dropout


# The trainers' AnimateDiff: the paper's stack without its inference-time parts (SparseCtrl, the
# motion LoRA), which are not trained here; naming them turns them on.
TRAINED_STACK = AnimateDiffConfig(controlnet="", motion_lora="")


@dataclasses.dataclass(frozen=True)
class AdaptationRunConfig:
    """What both adaptation trainers share: the model, optimizer, precision and the run folder."""

    animatediff: AnimateDiffConfig = TRAINED_STACK  # a2a_jax.pretrained.AnimateDiffConfig fields, or one name (resolve_large)
    tiny_model: bool = False  # animatediff.base empty: build a tiny random model under out_dir (CPU smoke)
    optim: AdamWConfig = AdamWConfig()
    precision: str = setting("float16", choices=PRECISIONS)  # autocast dtype (parameters stay float32)
    gradient_checkpointing: bool = False  # recompute activations in the backward pass (less memory, slower)
    seed: int = 0  # seeds the noise, timesteps and batches
    resume: bool = False  # continue the run in out_dir from its newest checkpoint
    log_every: int = setting(10, min=1)  # steps between log lines
    ckpt_every: int = setting(200, min=1)  # steps between checkpoints
    keep_checkpoints: int = setting(2, min=1)  # newest checkpoints kept


@dataclasses.dataclass(frozen=True)
class FinetuneConfig(AdaptationRunConfig):
    data: ClipDataConfig = ClipDataConfig()
    steps: int = setting(2000, min=1)  # optimizer steps in all
    batch_size: int = setting(4, min=1)  # clips per step
    text_drop_prob: float = setting(0.1, min=0, max=1)  # probability of the empty prompt per clip
    out_dir: str = "runs/finetune"  # run folder: checkpoints, logs, the motion adapter


@dataclasses.dataclass(frozen=True)
class DreamBoothConfig(AdaptationRunConfig):
    data: StillsDataConfig = StillsDataConfig()
    identifier: str = ""  # "" -> the environment's DreamBooth prompt from the dataset (configs/prompts.yaml)
    lora: LoraConfig = LoraConfig()
    steps: int = setting(800, min=1)  # optimizer steps in all
    batch_size: int = setting(1, min=1)  # stills per step
    out_dir: str = "runs/dreambooth"  # run folder: checkpoints, logs, the LoRA folder
