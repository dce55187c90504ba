# a2a collect: the stand-in prior's "web" corpus. All 50 MetaWorld v3 tasks, metaworld's own
# scripted policies on its CPU reference envs (source: reference), rendered in another visual
# domain than the in-domain data (camera corner3 instead of the moved corner2; colours rotated
# and a warm light: render.web_look), captioned per task (a2a_jax.prompts.corpus_captions).
# 64x64 frames: the prior's codec (a2a_jax.train.prior) pools them to 16x16x4 latents.
out: outputs/corpus
source: reference
tasks: [assembly, basketball, bin-picking, box-close, button-press, button-press-topdown,
        button-press-topdown-wall, button-press-wall, coffee-button, coffee-pull, coffee-push, dial-turn,
        disassemble, door-close, door-lock, door-open, door-unlock, drawer-close, drawer-open, faucet-close,
        faucet-open, hammer, hand-insert, handle-press, handle-press-side, handle-pull, handle-pull-side,
        lever-pull, peg-insert-side, peg-unplug-side, pick-out-of-hole, pick-place, pick-place-wall,
        plate-slide, plate-slide-back, plate-slide-back-side, plate-slide-side, push, push-back, push-wall,
        reach, reach-wall, shelf-place, soccer, stick-pull, stick-push, sweep, sweep-into, window-close,
        window-open]
policies:
  - {name: expert, p_expert: 1.0, episodes: 5}
batch_size: 5              # one shard per task
max_steps: 60                # recorded steps = 180 env steps
steps_after_success: 3
action_repeat: 3           # one frame every 3 env steps: the clip rate of 1 + 8 frames over an episode
render:
  height: 64
  width: 64
  camera: corner3
  camera_pos: null         # the model's own corner3
  fast: true
  web_look: true
