# a2a collect, CPU smoke size: drawer-open, 3 expert + 2 suboptimal episodes of at most 40
# steps, 2 envs at a time (so one shard is padded), 64x64 fast renders. tests/test_data.py uses it.
out: outputs/demos/tiny
tasks: [drawer-open]
policies:
  - {name: expert, p_expert: 1.0, episodes: 3}
  - {name: suboptimal, p_expert: 0.3, episodes: 2}
batch_size: 2
max_steps: 40
steps_after_success: 10
seed: 0
compress: true
render:
  height: 64
  width: 64
  camera: corner2
  camera_pos: [0.75, 0.075, 0.7]
  fast: true
  flip_vertical: true
