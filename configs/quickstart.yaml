# a2a quickstart: the paper's MetaWorld experiment in miniature, CPU size (a2a_jax/eval/miniature.py;
# every key's default is MiniatureConfig's). The stand-in prior (trained on the 50-task corpus in
# another visual domain) is adapted with demos of the seen tasks and evaluated on seen (*) and
# unseen tasks. GPU size: config=miniature_gpu.
# The prior's own-domain table at this size: the miniature's four tasks, 2 held-out episodes and 4
# clips each per view (the whole check, 14 tasks: bench/prior_quality.py; docs/miniature.md).
prior_domain:
  tasks: [door-close, reach, drawer-close, button-press]
  episodes: 2
  clips: 4
