# a2a fvd: FVD of free-form generation and continued denoising (paper Tables "FVD Scores with
# Free-form Generation" / "with Continued Denoising"): 1,000 videos per set (7 seen, 7 unseen
# MetaWorld tasks), methods x seen/unseen; free-form videos of 9 frames, continued denoising of 16.
# Real clips: a demos dataset (a2a collect config=collect_fvd) holding all 14 tasks. I3D: a local
# Kinetics-400 checkpoint (pytorch-i3d rgb_imagenet.pt or StyleGAN-V i3d_torchscript.pt); nothing is
# downloaded. `large`: the AnimateDiff stack (a2a_jax/pretrained.py, checkpoints/<public repo>); finetune
# and dreambooth put runs/finetune/motion_adapter, runs/dreambooth/lora on it (configs/paper/large/).
# Memory: 1,000 clips of 16 x 512^2 frames are 12.6 GB of host RAM per set.
methods:
  - {name: vanilla-animatediff, mode: vanilla, large: animatediff}
  - {name: in-domain-only, mode: indomain, indomain: runs/indomain, large: animatediff}
  - {name: direct-finetuning, mode: finetune, large: paper/large/finetuned}
  - {name: subject-customization, mode: dreambooth, large: paper/large/dreambooth}
  - {name: prob-adaptation, mode: pa, indomain: runs/indomain, large: animatediff}
  - {name: inverse-prob-adaptation, mode: ipa, indomain: runs/indomain, large: animatediff}
