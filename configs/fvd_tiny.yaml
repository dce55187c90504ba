# Tiny a2a fvd for tests / CPU smoke runs: stand-in codec, in-domain runs standing in for the
# large model, random-weight tiny I3D (outputs say so), 4 videos per set, 2 DDIM steps, 9-frame videos.
base: fvd
methods:
  - {name: in-domain-only, mode: indomain, indomain: runs/indomain_fvd_tiny}
  - {name: vanilla, mode: vanilla, large: runs/indomain_fvd_tiny, large_kind: indomain}
  - {name: ipa, mode: ipa, indomain: runs/indomain_fvd_tiny, large: runs/indomain_fvd_tiny, large_kind: indomain}
demos: outputs/demos/fvd_tiny
seen_tasks: [reach, door-close]
unseen_tasks: [door-open]
videos: 4
batch_size: 2
codec: standin
sampler: {num_steps: 2}
continued: {num_steps: 2, frames: 9}
i3d:
  checkpoint: ""
  random_init: true
  model: {resolution: 32, width_divisor: 16}
  batch_size: 4
out_dir: outputs/fvd_tiny
