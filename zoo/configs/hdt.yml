# HDT hyper-parameters per zoo dataset, rl-zoo3 style. `default` holds the paper's values
# (HDTConfig.paper(), where HDTAgent's own defaults differ: those are the cross-task values,
# zoo/results/defaults/); an entry lists only what differs from it, each with a one-line reason
# and, after `why:`, the README that holds its measurements.
default:
  batch_size: 64
  context_length: 20
  learning_rate: 1.0e-4
  weight_decay: 1.0e-4
  warmup_steps: 10000
  grad_clip: 0.25
  ema_decay: 0.0
  embed_dim: 128
  n_layers: 3
  n_heads: 1
  dropout: 0.1
  past_actions: keep
  timestep_mode: episode
  subgoal_method: reward_rate
  high_level_steps: all
  relative_subgoal: false
  # Budget of a benchmark run (the paper: 100k steps, 100 evaluation episodes every 1k).
  total_steps: 100000
  eval_freq: 1000
  eval_episodes: 100

hdt/pointmaze/umaze-goal-v0:
  # A 2k-step budget: a small, fast model, a short warm-up and a larger learning rate.
  # why: zoo/results/defaults/README.md#why-the-entries-are-set-as-they-are
  learning_rate: 1.0e-3
  warmup_steps: 100
  embed_dim: 64
  n_layers: 2
  context_length: 10
  batch_size: 32
  # Goal-observed expert data is clean; dropout only slows a short run down.
  dropout: 0.0
  total_steps: 2000
  eval_freq: 500
  eval_episodes: 20

# D4RL-maze2d-style PointMaze (4-D observation, fixed evaluation target, sparse reward), on a
# 2-core budget; the model is the best trial of an Optuna study on Medium (`hdt-hand-picked`
# in variants.yml keeps the values it replaced).
# why: zoo/results/hierarchy/README.md#why-the-entries-are-set-as-they-are
hdt/pointmaze/umaze-v0: &hdt_maze
  # The study's model: half width, 2 layers, a 10x larger learning rate with a short warm-up
  # (a short budget never leaves a 10k-step warm-up at 1e-4), a 5-step context and acting with
  # a weight average over ~100 steps.
  embed_dim: 64
  n_layers: 2
  batch_size: 64
  learning_rate: 1.0535240415908067e-3
  warmup_steps: 200
  dropout: 0.0631031262012126
  context_length: 5
  ema_decay: 0.99
  # Most episodes earn no reward: hindsight labels there; the high level learns where it lies.
  subgoal_method: reward_rate_hindsight
  high_level_steps: rewarded
  # Where no reward lies ahead, the label is the state 25 steps on, not the episode's final
  # state: a near target makes the low level lean on its sub-goal.
  subgoal_options: {fallback: 25}
  # Past actions kept, the low level copies them instead of following its sub-goal.
  past_actions: remove
  # The sub-goal is the whole state as an offset from the state; acting, the low level is
  # asked to arrive at the high level's positions at rest (rest_dims: the velocity), which
  # positions alone cannot say: the data never holds still, so it is never told to brake.
  relative_subgoal: true
  subgoal_dims: null
  rest_dims: [2, 3]
  # Episodes are cuts of one continuing run, and an eval episode outlasts every one of them:
  # steps since the context's start, not since the cut.
  timestep_mode: window
  # The paper's protocol (evaluate every 1k steps, report the best) at the study's budget,
  # where its values peak: a longer run keeps the best and loses on the final model.
  total_steps: 5000
  eval_freq: 1000
  eval_episodes: 50
# Medium and Large: a high level that sees a goal (its episode's final state in training,
# where the data earned its reward when acting), so it learns the way from every step; every
# label the state 25 steps on. Variants measured before pin the entry of then (maze_entry_1218
# in variants.yml); UMaze keeps the entry above.
# why: zoo/results/hierarchy/goal/README.md#why-the-entries-are-set-as-they-are
hdt/pointmaze/medium-v0: &hdt_goal_maze
  <<: *hdt_maze
  goal_dims: [0, 1]
  subgoal_method: fixed_horizon
  subgoal_options: {horizon: 25}
  high_level_steps: all
  # Its own past sub-goals in its context, the high level extrapolates them, not the goal.
  past_subgoals: remove
  # The data never holds still at a target, so near the goal the high level proposes states
  # around it and the point circles it: the goal is the proposal wherever it is nearer.
  snap_to_goal: true
hdt/pointmaze/large-v0: *hdt_goal_maze

# MuJoCo locomotion medium data (dense reward, 1000-step episodes). The reward per step grows
# with speed, so the paper's reward-rate labels lie near an episode's end and neither level
# uses them; labels a fixed number of steps ahead (the paper's ablation selector) are used.
# `hdt-reward-rate` keeps the paper's labels.
# why: zoo/results/locomotion/README.md#why-the-entries-are-set-as-they-are
hdt/halfcheetah/medium-v0: &hdt_locomotion
  # A 3k-step budget (returns flatten early): the maze entries' small model, a gentler rate.
  embed_dim: 64
  n_layers: 2
  batch_size: 32
  learning_rate: 3.0e-4
  warmup_steps: 200
  # Labels 10 steps ahead: both levels use their inputs.
  subgoal_method: fixed_horizon
  subgoal_options: {horizon: 10}
  total_steps: 3000
  eval_freq: 1000
  # 20 episodes of up to 1000 steps, played at once (the cost of a few played alone).
  eval_episodes: 20
  # Act with the sliding window of the last K steps: the cached context restarted from its
  # last 3K/4 (the benchmark's default, fine on the mazes) loses return on Hopper.
  eval_context_keep: null
# Hopper: the best trial of an Optuna study there; both its changes, the smaller model and
# labels 5 steps ahead, are needed.
# why: zoo/results/tuning/hopper/README.md#why-the-entries-are-set-as-they-are
hdt/hopper/medium-v0: &hdt_hopper
  <<: *hdt_locomotion
  n_layers: 1
  context_length: 10
  batch_size: 64
  learning_rate: 2.5418685022113297e-4
  dropout: 0.14464640302317863
  subgoal_options: {horizon: 5}
  # Since 2026-12-24 (issue 48): the high level learns from the best quarter of the episodes
  # (the low level from all) and the agent acts with a weight average; the study's trial alone
  # swung 1.8x to 6.6x DT's between evaluations on Hopper's sets held out (`hdt-hopper-1223`).
  # why: zoo/results/heldout/README.md#a-fourth-hopper-set-a-candidate-that-does-not-lag-written-before-its-runs
  high_level_top_share: 0.25
  ema_decay: 0.999
# The entry above, not tuned on these tasks.
hdt/walker2d/medium-v0: &hdt_walker2d
  <<: *hdt_locomotion
  # Every algorithm's return still climbs at 3k steps on Walker2d: twice the budget.
  # why: zoo/results/locomotion/README.md#why-the-entries-are-set-as-they-are
  total_steps: 6000
hdt/ant/medium-v0: *hdt_locomotion
# The second medium sets (and Hopper's third, medium-c; issue 48), the replay sets and the
# medium-expert sets (issue 44): each task's medium entry, tuned on none of them.
hdt/hopper/medium-b-v0: *hdt_hopper
hdt/hopper/medium-c-v0: *hdt_hopper
hdt/hopper/medium-d-v0: *hdt_hopper
hdt/hopper/medium-replay-v0: *hdt_hopper
hdt/hopper/medium-expert-v0: *hdt_hopper
hdt/walker2d/medium-b-v0: *hdt_walker2d
hdt/walker2d/medium-replay-v0: *hdt_walker2d
hdt/walker2d/medium-expert-v0: *hdt_walker2d
hdt/halfcheetah/medium-b-v0: *hdt_locomotion
hdt/halfcheetah/medium-replay-v0: *hdt_locomotion
hdt/halfcheetah/medium-expert-v0: *hdt_locomotion
hdt/ant/medium-b-v0: *hdt_locomotion
hdt/ant/medium-replay-v0: *hdt_locomotion
hdt/ant/medium-expert-v0: *hdt_locomotion

# FrankaKitchen complete, the zoo's scripted demonstrations (zoo/experts/kitchen.py) and the
# official human ones: the locomotion entry, not tuned here. The data's reward counts the tasks
# holding at each step (D4RL's layout), so the paper's reward-rate labels would lie at the
# episode's end (Hopper's failure): labels 10 steps ahead. The eval env pays each task once
# (return: tasks completed, 0-4), 280-step episodes.
hdt/kitchen/complete-v0: &hdt_kitchen
  <<: *hdt_locomotion
  # HDT's evaluations still climbed at 3k steps: twice the budget.
  # why: zoo/results/kitchen/README.md#why-the-entries-are-set-as-they-are
  total_steps: 6000
D4RL/kitchen/complete-v2: *hdt_kitchen

# Adroit human: 25 demonstrations a task, the zoo's (zoo/datasets/adroit.py) and the official
# ids alike; zoo/results/adroit/ has the measurements. The locomotion entry, evaluated more
# often: an evaluation of 20 episodes of 200 steps costs seconds.
hdt/door/human-v0: &hdt_adroit
  <<: *hdt_locomotion
  eval_freq: 500
hdt/hammer/human-v0: *hdt_adroit
hdt/pen/human-v0: *hdt_adroit
hdt/relocate/human-v0: *hdt_adroit
D4RL/door/human-v2: *hdt_adroit
D4RL/hammer/human-v2: *hdt_adroit
D4RL/pen/human-v2: *hdt_adroit
D4RL/relocate/human-v2: *hdt_adroit

# MiniGrid (zoo/datasets/minigrid.py): Discrete(7) actions, the flat symbolic state, sparse
# reward on reaching the goal, episodes of tens of steps. HDTAgent's own defaults (the values
# that work across the zoo's tasks, zoo/results/defaults/), written out over the paper's; not
# tuned here. A 3k-step budget, 50 evaluation episodes (short) every 1k.
hdt/minigrid/fourrooms-v0: &hdt_minigrid
  batch_size: 64
  context_length: 5
  learning_rate: 1.0e-3
  warmup_steps: 200
  ema_decay: 0.99
  embed_dim: 64
  n_layers: 2
  past_actions: remove
  timestep_mode: window
  subgoal_method: auto
  high_level_steps: auto
  relative_subgoal: true
  total_steps: 3000
  eval_freq: 1000
  eval_episodes: 50
hdt/minigrid/doorkey-8x8-v0: *hdt_minigrid
hdt/minigrid/multiroom-n4-s5-v0: *hdt_minigrid

# CartPole expert (zoo/datasets/locomotion.py): Discrete(2) actions, reward 1 every step. The
# MiniGrid entry, with the labels of the dense tasks: "auto" would read a reward that never
# varies as sparse and label by reward rate, which says nothing where every step pays the same.
hdt/cartpole/expert-v0:
  <<: *hdt_minigrid
  subgoal_method: fixed_horizon
  subgoal_options: {horizon: 10}
  high_level_steps: all
  eval_episodes: 20
