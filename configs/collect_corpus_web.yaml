# a2a collect: the "web-like" corpus of the stand-in prior. All 50 MetaWorld v3 tasks, 20 episodes
# each, metaworld's scripted policies on its CPU reference envs with per-episode Gaussian action
# noise (std 0, 0.1 or 0.3), each episode seen from its own camera in its own look
# (ports.corpus_views): 30% one of metaworld's named cameras other than the in-domain corner2 /
# corner4, 70% a random free camera around the table outside a 25-degree cone of the in-domain
# view, in one of 7 recolourings / relightings (ports.textures.LOOKS, none the in-domain look).
# 64x64 frames, one every 3 env steps, as the one-camera corpus (configs/collect_corpus.yaml).
base: collect_corpus
out: outputs/corpus_web
policies:
  - {name: expert, p_expert: 1.0, episodes: 20}
render:
  camera: ""               # views choose each episode's camera
  camera_pos: null
  web_look: false          # views choose each episode's look
views:
  looks: [web, web_cool, swap_rb, hue_60, hue_300_dim, hue_150_noise, swap_gb_noise]
  cameras: [topview, corner, corner3, behindGripper, gripperPOV]
  random_poses: 0.7
  noise_scales: [0.0, 0.1, 0.3]
