# CQL (zoo/peers.py: d3rlpy's) per zoo dataset. `default` is d3rlpy's D4RL reproduction
# (reproductions/offline/cql.py): 256-unit MLPs, batch 256, actor rate 1e-4, critic 3e-4,
# 10 sampled actions, the penalty's weight tuned by a Lagrange multiplier (start e, threshold
# 10), conservative weight 5, and 10 on the "medium" locomotion sets as that script does.
# The budgets give every peer the wall-clock of HDT's training run.
# why: zoo/results/peers/README.md#the-budget
default:
  total_steps: 100000
  eval_freq: 1000
  eval_episodes: 100

hdt/pointmaze/umaze-v0: &cql_maze
  total_steps: 1000
  eval_freq: 200
  eval_episodes: 50
hdt/pointmaze/medium-v0:
  <<: *cql_maze
  total_steps: 1500
  eval_freq: 300
hdt/pointmaze/large-v0:
  <<: *cql_maze
  total_steps: 1500
  eval_freq: 300

hdt/halfcheetah/medium-v0: &cql_locomotion
  conservative_weight: 10.0
  total_steps: 1500
  eval_freq: 500
  eval_episodes: 20
hdt/hopper/medium-v0: &cql_hopper
  <<: *cql_locomotion
  total_steps: 600
  eval_freq: 200
hdt/walker2d/medium-v0: &cql_walker2d
  <<: *cql_locomotion
  total_steps: 1800
  eval_freq: 300
hdt/ant/medium-v0: &cql_ant
  <<: *cql_locomotion
  total_steps: 1200
  eval_freq: 400
# The second medium sets, the replay sets and the medium-expert sets (issues 44, 48): each
# task's medium entry (without one a set would run the 100k-step default).
hdt/hopper/medium-b-v0: *cql_hopper
hdt/hopper/medium-c-v0: *cql_hopper
hdt/hopper/medium-d-v0: *cql_hopper
hdt/hopper/medium-replay-v0: *cql_hopper
hdt/hopper/medium-expert-v0: *cql_hopper
hdt/walker2d/medium-b-v0: *cql_walker2d
hdt/walker2d/medium-replay-v0: *cql_walker2d
hdt/walker2d/medium-expert-v0: *cql_walker2d
hdt/halfcheetah/medium-b-v0: *cql_locomotion
hdt/halfcheetah/medium-replay-v0: *cql_locomotion
hdt/halfcheetah/medium-expert-v0: *cql_locomotion
hdt/ant/medium-b-v0: *cql_ant
hdt/ant/medium-replay-v0: *cql_ant
hdt/ant/medium-expert-v0: *cql_ant

hdt/kitchen/complete-v0: &cql_kitchen
  total_steps: 2400
  eval_freq: 400
  eval_episodes: 20
D4RL/kitchen/complete-v2: *cql_kitchen
hdt/door/human-v0: &cql_adroit
  <<: *cql_kitchen
  total_steps: 3000
  eval_freq: 500
hdt/hammer/human-v0: *cql_adroit
hdt/pen/human-v0: *cql_adroit
hdt/relocate/human-v0: *cql_adroit
