# a2a collect: the paper's DMC adaptation set for humanoid walking (§4: "we collect 20
# demonstrations for adaptation" of Dog and Humanoid walking): 20 episodes of a TD-MPC agent
# trained on the ground-truth reward, rendered from dm_control camera 0 at 480x480 as
# Video-TADPoLe renders humanoid. Two steps (README, DMC section):
#   a2a supervise config=tdmpc_dmc reward.source=ground_truth seeds=[1]
#   a2a collect config=collect_dmc agent=runs/supervise_dmc/dmc-humanoid-walk/ground_truth/seed_1
# Episode length: 150 agent steps at action repeat 2 = 300 control steps (7.5 s), the official
# episode (adapt2act cfgs/tasks/humanoid.yaml episode_length 300/action_repeat; TADPoLe's
# custom_envs/humanoid.py time limit 7.5 s at 25 ms control steps), which the agent was trained
# and evaluated on, not the suite's 1,000. Frames are one per agent step (151 per episode), as
# the TADPoLe reward sees them. Dog: config=collect_dmc_dog.
out: outputs/demos/dmc_humanoid
tasks: [dmc-humanoid-walk]
policies:
  - {name: expert, p_expert: 1.0, episodes: 20}
action_repeat: 2           # as the agent was trained (tdmpc_dmc.yaml)
batch_size: 20             # envs simulated (and planned) together = episodes per shard
max_steps: 150             # agent steps per episode
steps_after_success: null  # DMC has no success signal: every episode runs max_steps
render:
  height: 480
  width: 480
  camera: back             # dm_control camera 0 of humanoid (tracking)
  natural_look: true       # Video-TADPoLe's procedural sky and grass
  camera_pos: null
  flip_vertical: false
