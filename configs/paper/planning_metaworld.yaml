# Paper Table "Visual Planning on MetaWorld" (and its step-count table): a2a eval-plan config=paper/planning_metaworld
# 6 methods x 9 tasks x 5 seeds x 3 rollouts; AnimateDiff stack; 25 DDIM steps; action repeat 2, 200 agent steps.
methods:
- {name: vanilla-animatediff, mode: vanilla, large: animatediff}
- {name: in-domain-only, mode: indomain, indomain: runs/indomain, large: animatediff}
- {name: direct-finetuning, mode: finetune, large: paper/large/finetuned}
- {name: subject-customization, mode: dreambooth, large: paper/large/dreambooth}
- {name: prob-adaptation, mode: pa, indomain: runs/indomain, large: animatediff}
- {name: inverse-prob-adaptation, mode: ipa, indomain: runs/indomain, large: animatediff}
tasks: [door-close, door-open, window-close, window-open, drawer-close, drawer-open, coffee-push, soccer, button-press]
sampler: {guidance: null}
out_dir: outputs/paper/planning_metaworld
