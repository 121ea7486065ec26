# Behavioural cloning (the paper's MLP with two hidden layers) per zoo dataset.
default:
  batch_size: 64
  hidden_size: 256
  learning_rate: 1.0e-4
  weight_decay: 1.0e-4
  warmup_steps: 0
  grad_clip: 0.25
  dropout: 0.1
  total_steps: 100000
  eval_freq: 1000
  eval_episodes: 100

hdt/pointmaze/umaze-goal-v0:
  # A 2k-step budget: a larger learning rate, no dropout (clean expert data), as for HDT.
  learning_rate: 1.0e-3
  dropout: 0.0
  total_steps: 2000
  eval_freq: 500
  eval_episodes: 20

# D4RL-maze2d-style PointMaze (4-D observation, fixed evaluation target, sparse reward).
# The budget of HDT's maze entry (5k steps, 50 evaluation episodes every 1k). On Medium an
# Optuna study's values (tuned/bc.yml, the same budget as HDT's study) are read over this entry.
# why: zoo/results/tuning/README.md#why-the-entries-are-set-as-they-are
hdt/pointmaze/umaze-v0: &bc_maze
  # The learning rate of the transformers' hand-picked maze entries.
  learning_rate: 1.0e-3
  batch_size: 32
  total_steps: 5000
  eval_freq: 1000
  eval_episodes: 50
hdt/pointmaze/medium-v0: *bc_maze
hdt/pointmaze/large-v0: *bc_maze

hdt/halfcheetah/medium-v0: &bc_locomotion
  # The transformers' locomotion budget, learning rate and evaluation.
  learning_rate: 3.0e-4
  batch_size: 32
  total_steps: 3000
  eval_freq: 1000
  eval_episodes: 20
# Hopper: the best trial of an Optuna study there.
# why: zoo/results/tuning/hopper/README.md#why-the-entries-are-set-as-they-are
hdt/hopper/medium-v0: &bc_hopper
  <<: *bc_locomotion
  learning_rate: 1.505145935574016e-3
  hidden_size: 128
  dropout: 0.03802514656971636
  batch_size: 256
  ema_decay: 0.99
# The entry above, not tuned on these tasks.
hdt/walker2d/medium-v0: &bc_walker2d
  <<: *bc_locomotion
  # Every algorithm's return still climbs at 3k steps on Walker2d: twice the budget.
  # why: zoo/results/locomotion/README.md#why-the-entries-are-set-as-they-are
  total_steps: 6000
hdt/ant/medium-v0: *bc_locomotion
# The second medium sets (and Hopper's third, medium-c; issue 48), the replay sets and the
# medium-expert sets (issue 44): each task's medium entry, tuned on none of them.
hdt/hopper/medium-b-v0: *bc_hopper
hdt/hopper/medium-c-v0: *bc_hopper
hdt/hopper/medium-d-v0: *bc_hopper
hdt/hopper/medium-replay-v0: *bc_hopper
hdt/hopper/medium-expert-v0: *bc_hopper
hdt/walker2d/medium-b-v0: *bc_walker2d
hdt/walker2d/medium-replay-v0: *bc_walker2d
hdt/walker2d/medium-expert-v0: *bc_walker2d
hdt/halfcheetah/medium-b-v0: *bc_locomotion
hdt/halfcheetah/medium-replay-v0: *bc_locomotion
hdt/halfcheetah/medium-expert-v0: *bc_locomotion
hdt/ant/medium-b-v0: *bc_locomotion
hdt/ant/medium-replay-v0: *bc_locomotion
hdt/ant/medium-expert-v0: *bc_locomotion

# FrankaKitchen complete (zoo/configs/hdt.yml says why): the locomotion entry, not tuned here.
hdt/kitchen/complete-v0: &bc_kitchen
  <<: *bc_locomotion
  # HDT's evaluations still climbed at 3k steps: twice the budget, as HDT's entry.
  # why: zoo/results/kitchen/README.md#why-the-entries-are-set-as-they-are
  total_steps: 6000
D4RL/kitchen/complete-v2: *bc_kitchen

# Adroit human: 25 demonstrations a task, the zoo's (zoo/datasets/adroit.py) and the official
# ids alike; zoo/results/adroit/ has the measurements. The locomotion entry, evaluated more
# often: an evaluation of 20 episodes of 200 steps costs seconds.
hdt/door/human-v0: &bc_adroit
  <<: *bc_locomotion
  eval_freq: 500
hdt/hammer/human-v0: *bc_adroit
hdt/pen/human-v0: *bc_adroit
hdt/relocate/human-v0: *bc_adroit
D4RL/door/human-v2: *bc_adroit
D4RL/hammer/human-v2: *bc_adroit
D4RL/pen/human-v2: *bc_adroit
D4RL/relocate/human-v2: *bc_adroit

# MiniGrid (zoo/datasets/minigrid.py): the transformers' budget, learning rate and evaluation.
hdt/minigrid/fourrooms-v0: &bc_minigrid
  learning_rate: 1.0e-3
  total_steps: 3000
  eval_freq: 1000
  eval_episodes: 50
hdt/minigrid/doorkey-8x8-v0: *bc_minigrid
hdt/minigrid/multiroom-n4-s5-v0: *bc_minigrid
hdt/cartpole/expert-v0:
  <<: *bc_minigrid
  eval_episodes: 20
