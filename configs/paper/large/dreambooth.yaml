# AnimateDiff stack with the DreamBooth LoRA (a2a dreambooth out_dir), merged as the official code does
dreambooth: runs/dreambooth/lora
