# a2a collect: the paper's adaptation set (§4.1): 25 expert videos for each of the 7 seen
# MetaWorld tasks, rendered at 512x512 from the moved corner2 camera. Meant for the GPU machine
# (about 175 episodes x ~100 frames); on CPU use config=collect_tiny.
render:
  height: 512
  width: 512
