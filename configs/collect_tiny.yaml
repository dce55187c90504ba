# a2a collect, CPU smoke size: drawer-open, 3 expert + 2 suboptimal episodes of at most 40
# steps, 2 envs at a time (so one shard is padded), 64x64 fast renders. tests/test_data.py uses it.
base: collect
out: outputs/demos/tiny
tasks: [drawer-open]
policies:
  - {name: expert, p_expert: 1.0, episodes: 3}
  - {name: suboptimal, p_expert: 0.3, episodes: 2}
batch_size: 2
max_steps: 40
render:
  height: 64
  width: 64
  fast: true
