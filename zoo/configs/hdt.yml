# HDT hyper-parameters per zoo dataset, rl-zoo3 style. `default` holds the paper's values
# (HDTConfig.paper(), where HDTAgent's own defaults differ: those are the cross-task values,
# zoo/results/defaults/); an entry lists only what differs from it, each with the reason.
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
  # A 2k-step budget on 2 CPU cores: a smaller, faster model with a short warm-up and a
  # larger learning rate reaches the expert's success rate; 10k warm-up steps would never
  # leave the warm-up. HDTAgent's defaults and the paper's configuration reach it too (3 seeds
  # and seed 0, zoo/results/defaults/): the task does not tell them apart, so the entry stays.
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

# D4RL-maze2d-style PointMaze (4-D observation, fixed evaluation target, sparse reward).
# Budgets fit the committed benchmark on 2 CPU cores, not the paper's 100k steps. Every
# option below is measured on hdt/pointmaze/medium-v0 (zoo/results/hierarchy/: the paper's
# HDT, `hdt-paper`, stays below random there); the model's values are the best trial of an
# Optuna study on Medium (zoo/results/tuning/, trial 3), which also wins on UMaze and Large
# (3 seeds, 5k steps: UMaze best 215.3 against 130.5 for the hand-picked values, Large 312.7
# against 114.3; zoo/results/hierarchy/mazes/). `hdt-hand-picked` in zoo/benchmark.py keeps
# the hand-picked values runnable (the study's trial 0).
hdt/pointmaze/umaze-v0: &hdt_maze
  # Half-width model, 2 layers, and a 10x larger learning rate with a short warm-up: a
  # short budget never leaves a 10k-step warm-up at 1e-4. A 5-step context (20: best 159.0
  # against 310.3, seed 0, positions as sub-goals) and acting with a weight average over
  # ~100 steps (without: 205.0).
  embed_dim: 64
  n_layers: 2
  batch_size: 64
  learning_rate: 1.0535240415908067e-3
  warmup_steps: 200
  dropout: 0.0631031262012126
  context_length: 5
  ema_decay: 0.99
  # 86% of the episodes earn no reward: hindsight labels there, and the high level learns
  # only where reward lies ahead.
  subgoal_method: reward_rate_hindsight
  high_level_steps: rewarded
  # Where no reward lies ahead, the label is the state 25 steps on (not the episode's final
  # state, the planner's target): the low level then leans on its sub-goal (its loss rises
  # 4.1-4.9x with the sub-goal shuffled), and on Large the return is higher (3 seeds, 5k:
  # best 312.7 against 267.4, final 241.5 against 131.8; UMaze the same within a point;
  # zoo/results/hierarchy/mazes/). Medium, below, takes the final state.
  subgoal_options: {fallback: 25}
  # Past actions kept, the low level copies them: driven by the goal as its sub-goal it
  # returns 23.2 with them, 56.0 without (5k steps, 10 episodes).
  past_actions: remove
  # The sub-goal is the whole state, velocity too, seen as an offset from the state; acting,
  # the low level is asked to arrive at the high level's positions at rest (rest_dims: the
  # velocity). With positions alone it cannot be told to brake, since the data never holds
  # still: 3 seeds at 5k, best 392.0 +- 5.9 against 281.5 +- 61.5 (hdt-positions), the goal
  # at rest as oracle 359.0 against 267.3 (zoo/results/hierarchy/, fourth pass). Whole,
  # absolute sub-goals without rest: 24.9 (hand-picked values, 5k steps).
  relative_subgoal: true
  subgoal_dims: null
  rest_dims: [2, 3]
  # Episodes are cuts of one continuing run, and an eval episode (600 steps) outlasts every
  # one of them (longest 389): steps since the context's start, not since the cut.
  timestep_mode: window
  # The paper evaluates every 1k steps and reports the best evaluation; an evaluation of 50
  # episodes, all at once with cached acting, costs 10-20 s here (zoo/results/evaluation/).
  # 5k steps: the study's budget, where its values peak (3 seeds with positions: best 281.5
  # +- 61.5 at 5k; run on to 20k, the best stays and the final falls from 235.7 to 151.1,
  # zoo/results/tuning/).
  total_steps: 5000
  eval_freq: 1000
  eval_episodes: 50
# Medium and Large: a goal-conditioned high level (zoo/results/hierarchy/goal/; 3 seeds, 5k
# steps, final return Medium 459.0 +- 2.4 against 382.4 +- 8.3, Large 565.7 +- 37.4 against
# 238.9 +- 89.9). The maze entry's high level learns only from the steps with reward ahead
# (Large 6%, Medium 12%), labelled with the goal there, and on Large proposes the goal from
# across the maze. Here it also sees a goal, as its offset from the position: in training its
# episode's final state (the planner's target, where an episode of this data ends), acting
# where the data earned its reward; so it learns the way from every step. Every label is the
# state 25 steps on, capped at the episode's end. The variants measured against the entry of
# before pin it (maze_entry_1218 in variants.yml). On UMaze the entry above stays: there the
# goal-conditioned low level stops at the rim of the reward region (finals 103.0, 223.9,
# 135.0 against 214.5 +- 1.5).
hdt/pointmaze/medium-v0: &hdt_goal_maze
  <<: *hdt_maze
  goal_dims: [0, 1]
  subgoal_method: fixed_horizon
  subgoal_options: {horizon: 25}
  high_level_steps: all
  # Its own past sub-goals in its context, the high level extrapolates them (Large: loss 96x
  # with them shuffled, 1.2x with the goal shuffled where the label changes; final 72.3).
  past_subgoals: remove
  # The data never holds still at a target, so near the goal the high level proposes states
  # around it and the point circles it: the goal is the proposal wherever it is nearer.
  snap_to_goal: true
hdt/pointmaze/large-v0: *hdt_goal_maze

# MuJoCo locomotion medium data (dense reward, 1000-step episodes; zoo/results/locomotion/).
# On Hopper the paper's reward-rate labels are one state per episode, 183 steps ahead on
# average (the reward per step grows as the hopper speeds up, so the best rate lies near the
# episode's end): the low level ignored its sub-goal (loss 1.00x with it shuffled) and the
# high level copied its last one. Labels a fixed number of steps ahead (fixed_horizon, the
# paper's ablation selector) make both levels use their inputs. `hdt-reward-rate` keeps the
# paper's labels on Hopper's entry of before.
hdt/halfcheetah/medium-v0: &hdt_locomotion
  # A 3k-step budget: the maze entries' small model, a gentler learning rate; evaluation
  # returns are flat from 1k steps on (Hopper, every algorithm, seed 0).
  embed_dim: 64
  n_layers: 2
  batch_size: 32
  learning_rate: 3.0e-4
  warmup_steps: 200
  # Labels 10 steps ahead: on Hopper the low level's loss rises 1.66x with the sub-goal
  # shuffled, the high level's 7.94x with the state shuffled on label-change steps.
  subgoal_method: fixed_horizon
  subgoal_options: {horizon: 10}
  total_steps: 3000
  eval_freq: 1000
  # 20 episodes of up to 1000 steps, played at once (the cost of a few played alone).
  eval_episodes: 20
  # Act with the sliding window of the last K steps, not the cached context restarted from
  # its last 3K/4 (the benchmark's default, measured on the mazes): on Hopper the restarts
  # cost HDT 1103.7 against 1290.3 (the seed-0 final model, the same 20 start states;
  # `python -m benchmarks.bench_eval`, zoo/results/locomotion/README.md).
  eval_context_keep: null
# Hopper: the best trial of an Optuna study there (zoo/results/tuning/hopper/, trial 3; 3 seeds,
# 3k steps, 20 episodes: best 1786.7 +- 169.0, final 1514.5 +- 83.6, against 1320.9 +- 113.2
# and 1157.4 +- 97.8 for the values above). Both changes are needed: labels 5 steps ahead on
# the model above 1316.6 +- 30.0 (`hdt-h5`), this model labelling 10 ahead 1385.3 +- 83.9
# (`hdt-trial3-h10`); DT with this model 1310.5 +- 12.6 (`dt-trial3-model`).
hdt/hopper/medium-v0:
  <<: *hdt_locomotion
  n_layers: 1
  context_length: 10
  batch_size: 64
  learning_rate: 2.5418685022113297e-4
  dropout: 0.14464640302317863
  subgoal_options: {horizon: 5}
# The entry above, not tuned on these tasks.
hdt/walker2d/medium-v0:
  <<: *hdt_locomotion
  # Every algorithm's return still climbs at 3k steps on Walker2d (3 seeds each, to about the
  # behaviour policy's deterministic 4,097 by 3k; zoo/results/locomotion/README.md): twice the
  # budget.
  total_steps: 6000
hdt/ant/medium-v0: *hdt_locomotion

# FrankaKitchen complete, the zoo's scripted demonstrations (zoo/datasets/kitchen.py) and the
# official human ones: the locomotion entry, not tuned here. The data's reward counts the tasks
# holding at each step (D4RL's layout), so the paper's reward-rate labels would lie at the
# episode's end (Hopper's failure): labels 10 steps ahead. The eval env pays each task once
# (return: tasks completed, 0-4), 280-step episodes.
hdt/kitchen/complete-v0: &hdt_kitchen
  <<: *hdt_locomotion
  # HDT's evaluations still climbed at 3k steps (tasks completed 1.1, 1.5, 1.85 at 1k, 2k,
  # 3k; seed 0): twice the budget.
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
