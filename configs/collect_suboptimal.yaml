# a2a collect: the paper's suboptimal adaptation set (§5, data quality): 25 suboptimal videos
# for each of the 7 seen MetaWorld tasks, 512x512 from the moved corner2 camera. Meant for the
# GPU machine; on CPU use config=collect_tiny.
base: collect
out: outputs/demos/suboptimal
policies:
  - {name: suboptimal, p_expert: 0.3, episodes: 25}   # the expert's action on 30% of steps, else uniform random
