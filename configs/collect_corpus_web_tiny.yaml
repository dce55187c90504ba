# a2a collect: the web-like corpus (configs/collect_corpus_web.yaml) at test size: two tasks, 4
# episodes of at most 8 steps each, two looks. tests/test_corpus_views.py uses it.
base: collect_corpus_web
out: outputs/corpus_web_tiny
tasks: [door-close, reach]
policies:
  - {name: expert, p_expert: 1.0, episodes: 4}
batch_size: 2
max_steps: 8
views:
  looks: [web, hue_150_noise]
  cameras: [corner, behindGripper]
  random_poses: 0.5
  noise_scales: [0.0, 0.3]
