"""Training step time of the adaptation trainers (``ports.adaptation``) at full size, random weights.

    python bench/bench_adaptation.py --tiny     # CPU smoke size (tiny UNets)
    python bench/bench_adaptation.py            # GPU: SD 1.5 UNet + motion adapter v1-5-2 configs

Rows:

* ``finetune``: one AdamW step of direct finetuning (motion modules trainable after
  ``freeze_unet2d_params``, 453M of 1,313M parameters at full size) on B clips of 1 + 8 frames,
  ε-prediction loss through ``ports.adaptation.denoising_loss``, autocast to the row's dtype
  (float32 weights; GradScaler for float16), with and without gradient checkpointing;
* ``dreambooth``: one step of DreamBooth LoRA (rank 8 on to_q / to_v) on the SD UNet2D, B stills
  (the text encoder's LoRA is left out: it is ~1% of the step).

``step ms`` is the mean over ``--repeats`` steps after one warm-up step; ``clips/s`` = B / step;
``peak GB`` = torch's peak allocated memory on the GPU (0 on CPU). Out-of-memory cells print OOM.
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import torch  # noqa: E402
from bench_animatediff import SD15_UNET, TINY_UNET, build_unet, sync, timed  # noqa: E402

import a2a_jax  # noqa: E402
from a2a_jax.tables import markdown_table  # noqa: E402
from ports.adaptation import autocast_for, denoising_loss  # noqa: E402


def train_step_fn(model, scheduler, x0, emb, precision, device):
    """One optimizer step over ``model``'s trainable parameters, as ``ports.adaptation.train_modules`` does it."""
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=1e-4, weight_decay=1e-2)
    scaler = torch.amp.GradScaler(device.type, enabled=precision == "float16")
    gen = torch.Generator().manual_seed(0)

    def step():
        opt.zero_grad(set_to_none=True)
        with autocast_for(device, precision):
            loss = denoising_loss(model, scheduler, x0, emb, gen)
        scaler.scale(loss).backward()
        scaler.unscale_(opt)
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        scaler.step(opt)
        scaler.update()
        return loss

    return step, sum(p.numel() for p in params)


def build_model(kind: str, tiny: bool, device: torch.device):
    """finetune: UNetMotionModel with only its motion modules trainable; dreambooth: SD UNet2D + LoRA."""
    from diffusers import UNet2DConditionModel
    from peft import LoraConfig

    torch.manual_seed(0)
    if kind == "finetune":
        model = build_unet(tiny, device)
        model.freeze_unet2d_params()
        return model.train()
    with device:
        model = UNet2DConditionModel(**(TINY_UNET if tiny else SD15_UNET)).requires_grad_(False)
    model.add_adapter(LoraConfig(r=8, lora_alpha=32, target_modules=["to_q", "to_v"], init_lora_weights="gaussian"))
    return model.train()


def cell(model, kind, text_dim, device, scheduler, precision, batch, latent, checkpointing, repeats):
    shape = (batch, 4, 9, latent, latent) if kind == "finetune" else (batch, 4, latent, latent)
    x0 = torch.randn(shape, device=device)
    emb = torch.randn(batch * (9 if kind == "finetune" else 1), 77, text_dim, device=device)
    if checkpointing:
        model.enable_gradient_checkpointing()
    else:
        model.disable_gradient_checkpointing()
    step, n_train = train_step_fn(model, scheduler, x0, emb, precision, device)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    seconds = timed(step, device, repeats)
    sync(device)
    peak = torch.cuda.max_memory_allocated(device) / 2**30 if device.type == "cuda" else 0.0
    return seconds, peak, n_train, sum(p.numel() for p in model.parameters())


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    from diffusers import DDIMScheduler

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tiny", action="store_true", help="tiny UNets, CPU-sized (default: full size)")
    p.add_argument("--kinds", default="finetune,dreambooth")
    p.add_argument("--latents", default=None, help="latent sides (default 64,32; tiny 8)")
    p.add_argument("--batches", default=None, help="batch sizes (default 1,4; tiny 1,2)")
    p.add_argument("--precisions", default=None, help="autocast dtypes (default bfloat16,float16; tiny float32)")
    p.add_argument("--checkpointing", default="0,1", help="gradient checkpointing off/on (0,1)")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.type == "cpu":
        torch.set_num_threads(1)
    scheduler = DDIMScheduler(beta_start=0.00085, beta_end=0.012, beta_schedule="linear", clip_sample=False)
    print(f"device {device} ({torch.cuda.get_device_name(device) if device.type == 'cuda' else 'cpu'}), "
          f"torch {torch.__version__}", flush=True)
    rows = [["kind", "latent", "precision", "ckpt", "batch", "trainable M", "step ms", "clips/s", "peak GB"]]
    text_dim = (TINY_UNET if args.tiny else SD15_UNET)["cross_attention_dim"]
    for kind in args.kinds.split(","):
        model = build_model(kind, args.tiny, device)
        for latent in [int(v) for v in (args.latents or ("8" if args.tiny else "64,32")).split(",")]:
            for precision in (args.precisions or ("float32" if args.tiny else "bfloat16,float16")).split(","):
                for ckpt in [bool(int(v)) for v in args.checkpointing.split(",")]:
                    for batch in [int(v) for v in (args.batches or ("1,2" if args.tiny else "1,4")).split(",")]:
                        head = [kind, str(latent), precision, "on" if ckpt else "off", str(batch)]
                        try:
                            s, peak, n_train, n_all = cell(model, kind, text_dim, device, scheduler, precision, batch,
                                                                  latent, ckpt, args.repeats)
                        except torch.OutOfMemoryError:
                            rows.append(head + ["OOM"] * 4)
                            torch.cuda.empty_cache()
                            continue
                        rows.append(head + [f"{n_train / 1e6:.2f} / {n_all / 1e6:.1f}", f"{s * 1e3:.1f}",
                                            f"{batch / s:.2f}", f"{peak:.1f}"])
                        print(" | ".join(rows[-1]), flush=True)
                        if device.type == "cuda":
                            torch.cuda.empty_cache()
        del model
    print(markdown_table(rows))


if __name__ == "__main__":
    main()
