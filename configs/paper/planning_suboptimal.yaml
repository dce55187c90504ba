# Paper Table "Probabilistic Adaptation with Suboptimal Data for Video Planning": a2a eval-plan config=paper/planning_suboptimal
# The in-domain model trained on the suboptimal demos (a2a collect config=collect_suboptimal; a2a train-indomain
# data.path=outputs/demos/suboptimal out_dir=runs/indomain_suboptimal); AnimateDiff stack.
methods:
- {name: in-domain-only, mode: indomain, indomain: runs/indomain_suboptimal, large: animatediff}
- {name: prob-adaptation, mode: pa, indomain: runs/indomain_suboptimal, large: animatediff}
- {name: inverse-prob-adaptation, mode: ipa, indomain: runs/indomain_suboptimal, large: animatediff}
tasks: [door-close, door-open, window-close, window-open, drawer-close, drawer-open, coffee-push, soccer, button-press]
sampler: {guidance: null}
out_dir: outputs/paper/planning_suboptimal
