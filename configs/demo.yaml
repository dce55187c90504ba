# a2a demo: a scripted-expert rollout of one MetaWorld task (or random/zero actions in a dmc-*
# task), rendered to GIF/MP4.
task: drawer-open
n_envs: 1          # rollouts rendered side by side
steps: 120         # env steps (metaworld allows 500)
seed: 0
out: outputs/demo.gif   # .gif or .mp4
fps: 20
render:
  height: 128
  width: 128
  camera: corner2
  camera_pos: [0.75, 0.075, 0.7]
  fast: true
  flip_vertical: true
physics:
  impl: jax
  solver_iterations: 10
  ls_iterations: 10
  max_geom_pairs: -1
  max_contact_points: 32
  max_mesh_vertices: 64
  cull_clearance: 0.01   # drop geom pairs never this close (m); -1 keeps them all
dmc_policy: random    # dmc-* tasks: random | zero
dmc_render:           # dmc-* tasks (camera "": dm_control camera 0, the TADPoLe tracking view)
  height: 480
  width: 480
  camera: ""
  camera_pos: null
  fast: false
  flip_vertical: false
  natural_look: false  # procedural sky + grass instead of the suite's checker floor
