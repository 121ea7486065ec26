# HDT hyper-parameters per zoo dataset, rl-zoo3 style. `default` holds the paper's values;
# an entry lists only what differs from it, each with the reason.
default:
  batch_size: 64
  context_length: 20
  learning_rate: 1.0e-4
  weight_decay: 1.0e-4
  warmup_steps: 10000
  grad_clip: 0.25
  embed_dim: 128
  n_layers: 3
  n_heads: 1
  dropout: 0.1
  subgoal_method: reward_rate
  # Budget of a benchmark run (the paper: 100k steps, 100 evaluation episodes every 1k).
  total_steps: 100000
  eval_freq: 1000
  eval_episodes: 100

hdt/pointmaze/umaze-goal-v0:
  # A 2k-step budget on 2 CPU cores: a smaller, faster model with a short warm-up and a
  # larger learning rate reaches the expert's success rate; 10k warm-up steps would never
  # leave the warm-up.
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
# Budgets fit the committed benchmark on 2 CPU cores (about 20 steps/s for this model on one
# thread), not the paper's 100k steps. Every option below is measured on
# hdt/pointmaze/medium-v0 in zoo/results/hierarchy/ (5k steps, seed 0, 50 episodes: the
# paper's HDT 2.6, this entry 109.0; 20k steps, 3 seeds: 13.3 for the paper's, seed 0, and
# 189.2 +- 19.3 for this entry, the best of 20 evaluations, zoo/results/RESULTS.md).
# On Medium an Optuna study's best trial (tuned/hdt.yml, read over this entry: a 5-step
# context, a weight average over ~100 steps, batch 64) replaces the hand-picked values below;
# `hdt-hand-picked` in zoo/benchmark.py keeps them runnable (zoo/results/tuning/).
hdt/pointmaze/umaze-v0: &hdt_maze
  # Half-width model, 2 layers, and a 10x larger learning rate with a short warm-up: a
  # short budget never leaves a 10k-step warm-up at 1e-4.
  embed_dim: 64
  n_layers: 2
  batch_size: 32
  learning_rate: 1.0e-3
  warmup_steps: 200
  # 86% of the episodes earn no reward: hindsight labels there, and the high level learns
  # only where reward lies ahead.
  subgoal_method: reward_rate_hindsight
  high_level_steps: rewarded
  # Where no reward lies ahead, the label is the state 25 steps on (not the episode's final
  # state, the planner's target): the low level then leans on its sub-goal (its loss rises
  # 4.9x with the sub-goal shuffled, against 1.7-2.0x), and the return rises a little
  # (Medium, 20k steps, 3 seeds, torch's initialisation: best 187.2 against 158.5, mean of
  # the 20 evaluations 112.2 against 100.0; zoo/results/hierarchy/h25/).
  subgoal_options: {fallback: 25}
  # Past actions kept, the low level copies them: driven by the goal as its sub-goal it
  # returns 23.2 with them, 56.0 without (5k steps, 10 episodes).
  past_actions: remove
  # Sub-goals are positions, seen as offsets from the state: HDT 24.9 with whole, absolute
  # sub-goals, 109.0 with these (5k steps).
  relative_subgoal: true
  subgoal_dims: [0, 1]
  # Episodes are cuts of one continuing run, and an eval episode (600 steps) outlasts every
  # one of them (longest 389): steps since the context's start, not since the cut.
  timestep_mode: window
  # The paper evaluates every 1k steps and reports the best evaluation; an evaluation of 50
  # episodes, all at once with cached acting, costs 10-20 s here (30-65 s before, 10 envs
  # with the sliding window, zoo/results/evaluation/), so every 1k of the 20k steps (20 of
  # them) is affordable.
  total_steps: 20000
  eval_freq: 1000
  eval_episodes: 50
hdt/pointmaze/medium-v0:
  <<: *hdt_maze
  # The tuned values (tuned/hdt.yml) were tuned at 5k steps and peak there: best 281.5 +-
  # 61.5 over 3 seeds at 5k; run on to 20k, seed 0's evaluations fall from 310 at 5k to
  # 107-184 after (zoo/results/tuning/). Its budget is theirs.
  total_steps: 5000
  # The sub-goal is the whole state, velocity too, as an offset; acting, the low level is
  # asked to arrive at the high level's positions at rest (rest_dims: the velocity). With
  # positions alone it cannot be told to brake, since the data never holds still: 3 seeds at
  # 5k, best 392.0 +- 5.9 against 281.5 +- 61.5 (hdt-positions), the goal at rest as oracle
  # 359.0 against 267.3 (zoo/results/hierarchy/, fourth pass).
  subgoal_dims: null
  rest_dims: [2, 3]
hdt/pointmaze/large-v0: *hdt_maze

hdt/hopper/medium-v0:
  # Locomotion on a 3k-step budget: the maze entries' small model, a gentler learning rate
  # (dense rewards, 1000-step episodes), and 5 evaluation episodes of up to 1000 steps.
  embed_dim: 64
  n_layers: 2
  batch_size: 32
  learning_rate: 3.0e-4
  warmup_steps: 200
  total_steps: 3000
  eval_freq: 1000
  eval_episodes: 5
