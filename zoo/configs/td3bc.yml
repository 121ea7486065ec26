# TD3+BC (zoo/peers.py: d3rlpy's) per zoo dataset. `default` is the paper's, one setting for
# every task (d3rlpy's reproductions/offline/td3_plus_bc.py): 256-unit MLPs, batch 256, rates
# 3e-4, alpha 2.5, target noise 0.2 clipped at 0.5, the actor updated every second step,
# standardised states. The budgets give every peer the wall-clock of HDT's training run.
# why: zoo/results/peers/README.md#the-budget
default:
  total_steps: 100000
  eval_freq: 1000
  eval_episodes: 100

hdt/pointmaze/umaze-v0: &td3bc_maze
  total_steps: 11500
  eval_freq: 2300
  eval_episodes: 50
hdt/pointmaze/medium-v0:
  <<: *td3bc_maze
  total_steps: 13000
  eval_freq: 2600
hdt/pointmaze/large-v0:
  <<: *td3bc_maze
  total_steps: 13000
  eval_freq: 2600

hdt/halfcheetah/medium-v0: &td3bc_locomotion
  total_steps: 15600
  eval_freq: 5200
  eval_episodes: 20
hdt/hopper/medium-v0: &td3bc_hopper
  <<: *td3bc_locomotion
  total_steps: 6600
  eval_freq: 2200
hdt/walker2d/medium-v0: &td3bc_walker2d
  <<: *td3bc_locomotion
  total_steps: 23400
  eval_freq: 3900
hdt/ant/medium-v0: &td3bc_ant
  <<: *td3bc_locomotion
  total_steps: 12300
  eval_freq: 4100
# The second medium sets, the replay sets and the medium-expert sets (issues 44, 48): each
# task's medium entry (without one a set would run the 100k-step default).
hdt/hopper/medium-b-v0: *td3bc_hopper
hdt/hopper/medium-c-v0: *td3bc_hopper
hdt/hopper/medium-d-v0: *td3bc_hopper
hdt/hopper/medium-replay-v0: *td3bc_hopper
hdt/hopper/medium-expert-v0: *td3bc_hopper
hdt/walker2d/medium-b-v0: *td3bc_walker2d
hdt/walker2d/medium-replay-v0: *td3bc_walker2d
hdt/walker2d/medium-expert-v0: *td3bc_walker2d
hdt/halfcheetah/medium-b-v0: *td3bc_locomotion
hdt/halfcheetah/medium-replay-v0: *td3bc_locomotion
hdt/halfcheetah/medium-expert-v0: *td3bc_locomotion
hdt/ant/medium-b-v0: *td3bc_ant
hdt/ant/medium-replay-v0: *td3bc_ant
hdt/ant/medium-expert-v0: *td3bc_ant

hdt/kitchen/complete-v0: &td3bc_kitchen
  total_steps: 22200
  eval_freq: 3700
  eval_episodes: 20
D4RL/kitchen/complete-v2: *td3bc_kitchen
hdt/door/human-v0: &td3bc_adroit
  <<: *td3bc_kitchen
  total_steps: 3000
  eval_freq: 500
hdt/hammer/human-v0: *td3bc_adroit
hdt/pen/human-v0: *td3bc_adroit
hdt/relocate/human-v0: *td3bc_adroit
