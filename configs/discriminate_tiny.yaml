# Small grid for tests / CPU smoke runs (the model comes from the caller or reward.*).
base: discriminate
reward:
  composition: {mode: vanilla}
  tadpole: {noise_level: null, alignment_scale: 10.0, recon_scale: 10.0, windows_per_call: 8}
  frames: {height: 16, width: 16}
context_windows: [4, 8]
strides: [2, 4]
noise_levels: [400, 700]
repeats: 2
video_steps: 24
out: outputs/discriminate_tiny.md
