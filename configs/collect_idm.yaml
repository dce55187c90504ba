# a2a collect: inverse-dynamics data (appendix): a mixture of expert and suboptimal trajectories
# of the 7 seen tasks, each part the size of an adaptation set (25 episodes per task), 512x512.
# Meant for the GPU machine; on CPU use config=collect_tiny.
base: collect
out: outputs/demos/idm
policies:
  - {name: expert, p_expert: 1.0, episodes: 25}
  - {name: suboptimal, p_expert: 0.3, episodes: 25}
