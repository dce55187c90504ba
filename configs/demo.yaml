# a2a demo: a scripted-expert rollout of one MetaWorld task (or random/zero actions in a dmc-*
# task), rendered to GIF/MP4.
render:
  fast: true
