# a2a quickstart config=quickstart_pilot: the unseen-task pilot of the CPU size. The quickstart's
# stages with every unseen task of the paper as a candidate and two rows: the oracle (the scripted
# expert's frames as the plan, through the IDM: can the IDM act on the task?) and in-domain only (is
# the task already solved without the prior?). Its last table line applies the rule
# (a2a_jax.eval.paired.select_unseen_tasks): a task qualifies when the oracle succeeds in >= 75% and
# in-domain only in < 100% of the rollouts; the quickstart's unseen tasks are the first two that do.
base: quickstart
out_dir: outputs/quickstart_pilot
unseen_tasks: [door-open, window-close, window-open, drawer-close, drawer-open, soccer, button-press]
methods: [oracle, indomain]
prior_domain:
  tasks: [door-close, reach]
  episodes: 1
  clips: 2
