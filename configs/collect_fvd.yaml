# a2a collect config=collect_fvd: the real clips of the two FVD tables: 25 expert videos for each of
# the 7 seen and 7 unseen MetaWorld tasks (1,000 clips per set are drawn from them), 512x512 from
# the moved corner2 camera, as the adaptation set (configs/collect.yaml). Meant for the GPU machine.
base: collect
out: outputs/demos/fvd
tasks: [assembly, dial-turn, reach, peg-unplug-side, lever-pull, coffee-push, door-close,
        door-open, window-close, window-open, drawer-close, drawer-open, soccer, button-press]
