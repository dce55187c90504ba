# Paper Table "Visual Planning on MetaWorld with AnimateLCM": a2a eval-plan config=paper/planning_animatelcm
# AnimateLCM stack (epiCRealism + AnimateLCM adapter + SparseCtrl RGB + LCM LoRA 0.8), LCM sampler, 25 steps
# (official cfgs/default.yaml plan_inf_steps, shared by src/visual_planning_lcm.py), w 2.5.
methods:
- {name: vanilla-animatelcm, mode: vanilla, large: animatelcm}
- {name: in-domain-only, mode: indomain, indomain: runs/indomain, large: animatelcm}
- {name: prob-adaptation, mode: pa, indomain: runs/indomain, large: animatelcm}
- {name: inverse-prob-adaptation, mode: ipa, indomain: runs/indomain, large: animatelcm}
tasks: [door-close, door-open, window-close, window-open, drawer-close, drawer-open, coffee-push, soccer, button-press]
sampler: {kind: lcm, guidance: null}
out_dir: outputs/paper/planning_animatelcm
