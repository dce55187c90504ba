# AnimateDiff stack with the directly finetuned motion module (a2a finetune out_dir)
motion_adapter: runs/finetune/motion_adapter
