# Small grid for tests / CPU smoke runs (the model comes from the caller or reward.*).
task: door-open
reward:
  source: tadpole
  tadpole: {alignment_scale: 10.0, recon_scale: 10.0}
  frames: {height: 16, width: 16, camera: corner2}
context_windows: [4, 8]
strides: [2, 4]
noise_levels: [400, 700]
repeats: 2
video_steps: 24
seed: 0
out: outputs/discriminate_tiny.md
