# Subject customization: DreamBooth LoRA on the SD 1.5 UNet + CLIP text encoder (paper §3.1.2): a2a dreambooth.
# 20 stills of one environment with its identifier prompt ("a [D] robot arm"); LoRA settings, lr and
# steps of the peft DreamBooth-LoRA example the official code loads its LoRA with; no prior preservation.
# The model: animatediff.base, SD 1.5 (diffusers layout; default checkpoints/stable-diffusion-v1-5); the
# motion adapter is not used here.
