# IQL (zoo/peers.py: d3rlpy's implicit Q-learning) per zoo dataset. `default` is d3rlpy's D4RL
# reproduction (reproductions/offline/iql.py): 256-unit MLPs, batch 256, rates 3e-4, expectile
# 0.7, beta 3, weights clipped at 100; its cosine decay of the actor's rate over 500k steps is
# left out (it keeps the rate above 99.9% of 3e-4 over these budgets). The budgets give every
# peer the wall-clock of HDT's training run on the dataset (BUDGETS below).
# why: zoo/results/peers/README.md#the-budget
default:
  total_steps: 100000
  eval_freq: 1000
  eval_episodes: 100

# PointMaze (maze2d's layout): IQL's paper has no maze2d rows; CORL's maze2d runs keep the
# locomotion values and the rewards as they are.
hdt/pointmaze/umaze-v0: &iql_maze
  total_steps: 8000
  eval_freq: 1600
  eval_episodes: 50
hdt/pointmaze/medium-v0:
  <<: *iql_maze
  total_steps: 9500
  eval_freq: 1900
hdt/pointmaze/large-v0:
  <<: *iql_maze
  total_steps: 9500
  eval_freq: 1900

# Locomotion: rewards times 1000 / (largest - smallest episode return), the paper's.
hdt/halfcheetah/medium-v0: &iql_locomotion
  reward_normalisation: returns
  total_steps: 11100
  eval_freq: 3700
  eval_episodes: 20
hdt/hopper/medium-v0: &iql_hopper
  <<: *iql_locomotion
  total_steps: 5100
  eval_freq: 1700
hdt/walker2d/medium-v0: &iql_walker2d
  <<: *iql_locomotion
  total_steps: 18000
  eval_freq: 3000
hdt/ant/medium-v0: &iql_ant
  <<: *iql_locomotion
  total_steps: 8700
  eval_freq: 2900
# The second medium sets, the replay sets and the medium-expert sets (issues 44, 48): each
# task's medium entry (without one a set would run the 100k-step default).
hdt/hopper/medium-b-v0: *iql_hopper
hdt/hopper/medium-c-v0: *iql_hopper
hdt/hopper/medium-d-v0: *iql_hopper
hdt/hopper/medium-replay-v0: *iql_hopper
hdt/hopper/medium-expert-v0: *iql_hopper
hdt/walker2d/medium-b-v0: *iql_walker2d
hdt/walker2d/medium-replay-v0: *iql_walker2d
hdt/walker2d/medium-expert-v0: *iql_walker2d
hdt/halfcheetah/medium-b-v0: *iql_locomotion
hdt/halfcheetah/medium-replay-v0: *iql_locomotion
hdt/halfcheetah/medium-expert-v0: *iql_locomotion
hdt/ant/medium-b-v0: *iql_ant
hdt/ant/medium-replay-v0: *iql_ant
hdt/ant/medium-expert-v0: *iql_ant

# Kitchen and Adroit: the paper's values there (beta 0.5, dropout 0.1 in the policy).
hdt/kitchen/complete-v0: &iql_kitchen
  weight_temp: 0.5
  actor_dropout: 0.1
  total_steps: 14400
  eval_freq: 2400
  eval_episodes: 20
D4RL/kitchen/complete-v2: *iql_kitchen
hdt/door/human-v0: &iql_adroit
  <<: *iql_kitchen
  total_steps: 3000
  eval_freq: 500
hdt/hammer/human-v0: *iql_adroit
hdt/pen/human-v0: *iql_adroit
hdt/relocate/human-v0: *iql_adroit
