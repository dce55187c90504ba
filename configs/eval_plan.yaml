# a2a eval-plan: visual planning success (paper Table "Visual Planning on MetaWorld"): 9 tasks x
# 5 seeds x 3 rollouts per method, 25 DDIM steps, closed loop (first action of every plan), the
# official env: each action repeated twice, 200 agent steps; step counts in env steps (x2).
# Large model: the paper's AnimateDiff stack (a2a_jax.pretrained: SD 1.5 + motion adapter v1-5-3 +
# SparseCtrl RGB + motion LoRA v1-5-3 under checkpoints/<public repo>; `a2a weights` lists them).
# Methods name their checkpoints; a missing one stops the run before any env work.
methods:
  - {name: vanilla-animatediff, mode: vanilla, large: animatediff}
  - {name: in-domain-only, mode: indomain, indomain: runs/indomain, large: animatediff}
  - {name: direct-finetuning, mode: finetune, large: paper/large/finetuned}
  - {name: subject-customization, mode: dreambooth, large: paper/large/dreambooth}
  - {name: prob-adaptation, mode: pa, indomain: runs/indomain, large: animatediff}
  - {name: inverse-prob-adaptation, mode: ipa, indomain: runs/indomain, large: animatediff}
tasks: [door-close, door-open, window-close, window-open, drawer-close, drawer-open, coffee-push, soccer, button-press]
