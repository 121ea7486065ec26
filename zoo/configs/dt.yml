# Decision transformer hyper-parameters per zoo dataset. `default`: the original DT's values;
# budget keys (total_steps, eval_freq, eval_episodes, checkpoint_freq) set the benchmark run.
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
  total_steps: 100000
  eval_freq: 1000
  eval_episodes: 100

hdt/pointmaze/umaze-goal-v0:
  # Same small, fast setting as HDT's entry, so the comparison is like for like.
  learning_rate: 1.0e-3
  warmup_steps: 100
  embed_dim: 64
  n_layers: 2
  context_length: 10
  batch_size: 32
  dropout: 0.0
  total_steps: 2000
  eval_freq: 500
  eval_episodes: 20

# D4RL-maze2d-style PointMaze (4-D observation, fixed evaluation target, sparse reward).
# The budget of HDT's maze entry (5k steps, 50 evaluation episodes every 1k). On Medium an
# Optuna study's values (tuned/dt.yml, the same search and budget as HDT's study) are read over
# this entry.
# why: zoo/results/tuning/README.md#why-the-entries-are-set-as-they-are
hdt/pointmaze/umaze-v0: &dt_maze
  # HDT's hand-picked maze model and schedule, and its options that apply to DT (no
  # past-action tokens, window timesteps), so the comparison is like for like.
  embed_dim: 64
  n_layers: 2
  batch_size: 32
  learning_rate: 1.0e-3
  warmup_steps: 200
  past_actions: remove
  timestep_mode: window
  total_steps: 5000
  eval_freq: 1000
  eval_episodes: 50
hdt/pointmaze/medium-v0: *dt_maze
hdt/pointmaze/large-v0: *dt_maze

hdt/halfcheetah/medium-v0: &dt_locomotion
  # Locomotion on a 3k-step budget: the maze entries' small model, a gentler learning rate
  # (dense rewards, 1000-step episodes), and 20 evaluation episodes of up to 1000 steps, as
  # HDT's entry.
  embed_dim: 64
  n_layers: 2
  batch_size: 32
  learning_rate: 3.0e-4
  warmup_steps: 200
  total_steps: 3000
  eval_freq: 1000
  eval_episodes: 20
  # Act with the sliding window of the last K steps, as HDT's entry: the cached context
  # restarted from its last 3K/4 (the benchmark's default, fine on the mazes) loses on Hopper.
  # why: zoo/results/locomotion/README.md#why-the-entries-are-set-as-they-are
  eval_context_keep: null
# Hopper: the best trial of an Optuna study there, which asks for a desired return of 3500; the
# zoo's `dt` asks for the data's best (Table 1's first column), Table 1's variants for their own.
# Hopper's alone: HDT's study values fell behind their entry on the other tasks.
# why: zoo/results/tuning/hopper/README.md#why-the-entries-are-set-as-they-are
hdt/hopper/medium-v0: &dt_hopper
  <<: *dt_locomotion
  learning_rate: 1.1108403632850382e-3
  warmup_steps: 500
  embed_dim: 32
  n_layers: 1
  context_length: 10
  dropout: 0.09745915757143722
  batch_size: 128
  ema_decay: 0.99
  target_return: 3500
# The entry above, not tuned on these tasks.
hdt/walker2d/medium-v0: &dt_walker2d
  <<: *dt_locomotion
  # Every algorithm's return still climbs at 3k steps on Walker2d: twice the budget.
  # why: zoo/results/locomotion/README.md#why-the-entries-are-set-as-they-are
  total_steps: 6000
hdt/ant/medium-v0: *dt_locomotion
# The second medium sets (and Hopper's third, medium-c; issue 48), the replay sets and the
# medium-expert sets (issue 44): each task's medium entry, tuned on none of them.
hdt/hopper/medium-b-v0: *dt_hopper
hdt/hopper/medium-c-v0: *dt_hopper
hdt/hopper/medium-d-v0: *dt_hopper
hdt/hopper/medium-replay-v0: *dt_hopper
hdt/hopper/medium-expert-v0: *dt_hopper
hdt/walker2d/medium-b-v0: *dt_walker2d
hdt/walker2d/medium-replay-v0: *dt_walker2d
hdt/walker2d/medium-expert-v0: *dt_walker2d
hdt/halfcheetah/medium-b-v0: *dt_locomotion
hdt/halfcheetah/medium-replay-v0: *dt_locomotion
hdt/halfcheetah/medium-expert-v0: *dt_locomotion
hdt/ant/medium-b-v0: *dt_locomotion
hdt/ant/medium-replay-v0: *dt_locomotion
hdt/ant/medium-expert-v0: *dt_locomotion

# FrankaKitchen complete (zoo/configs/hdt.yml says why): the locomotion entry, not tuned here.
hdt/kitchen/complete-v0: &dt_kitchen
  <<: *dt_locomotion
  # HDT's evaluations still climbed at 3k steps: twice the budget, as HDT's entry.
  # why: zoo/results/kitchen/README.md#why-the-entries-are-set-as-they-are
  total_steps: 6000
D4RL/kitchen/complete-v2: *dt_kitchen

# Adroit human: 25 demonstrations a task, the zoo's (zoo/datasets/adroit.py) and the official
# ids alike; zoo/results/adroit/ has the measurements. The locomotion entry, evaluated more
# often: an evaluation of 20 episodes of 200 steps costs seconds.
hdt/door/human-v0: &dt_adroit
  <<: *dt_locomotion
  eval_freq: 500
hdt/hammer/human-v0: *dt_adroit
hdt/pen/human-v0: *dt_adroit
hdt/relocate/human-v0: *dt_adroit
D4RL/door/human-v2: *dt_adroit
D4RL/hammer/human-v2: *dt_adroit
D4RL/pen/human-v2: *dt_adroit
D4RL/relocate/human-v2: *dt_adroit

# MiniGrid (zoo/datasets/minigrid.py): HDT's entry's model, schedule and budget, so the
# comparison is like for like; the target return is the data's best (DT's default, "max").
hdt/minigrid/fourrooms-v0: &dt_minigrid
  batch_size: 64
  context_length: 5
  learning_rate: 1.0e-3
  warmup_steps: 200
  ema_decay: 0.99
  embed_dim: 64
  n_layers: 2
  timestep_mode: window
  total_steps: 3000
  eval_freq: 1000
  eval_episodes: 50
hdt/minigrid/doorkey-8x8-v0: *dt_minigrid
hdt/minigrid/multiroom-n4-s5-v0: *dt_minigrid
hdt/cartpole/expert-v0:
  <<: *dt_minigrid
  eval_episodes: 20
