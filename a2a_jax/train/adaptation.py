"""Adapting AnimateDiff itself (paper §3.1.1–3.1.2): ``a2a finetune`` and ``a2a dreambooth``.

CLI glue only; the configs live in :mod:`ports.adaptation_config`, the torch trainers in
:mod:`ports.adaptation` (imported lazily, so this module loads without torch).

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
checkpoint. The output folder is locked for the run (:mod:`a2a_jax.runs`).
"""

from __future__ import annotations

from typing import Sequence

from a2a_jax.config import load_cli_config
from ports.adaptation_config import DreamBoothConfig, FinetuneConfig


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
