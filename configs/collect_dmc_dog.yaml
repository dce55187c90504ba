# a2a collect: the paper's DMC adaptation set for dog walking (§4: 20 demonstrations): 20 episodes
# of a TD-MPC agent trained on the ground-truth reward, rendered from dm_control camera 0 at
# 512x512 as Video-TADPoLe renders dog. Two steps (README, DMC section):
#   a2a supervise config=tdmpc_dmc_dog reward.source=ground_truth seeds=[1]
#   a2a collect config=collect_dmc_dog agent=runs/supervise_dmc/dmc-dog-walk/ground_truth/seed_1
# Episode length: 150 agent steps at action repeat 2 = 300 control steps (4.5 s), the official
# episode (adapt2act cfgs/tasks/dog.yaml episode_length 300/action_repeat; TADPoLe's
# custom_envs/dog.py time limit 4.5 s at 15 ms control steps), not the suite's 1,000.
base: collect_dmc
out: outputs/demos/dmc_dog
tasks: [dmc-dog-walk]
render:
  height: 512
  width: 512
  camera: y-axis           # dm_control camera 0 of dog (tracking)
