# What a run record's unnamed hyper-parameters ran at. An older run's identity (config.json's
# `hyperparameters`) named only what the config files gave (the `default:` block and the entry;
# zoo/README.md's benchmark section says until when); every other field ran at the library's
# default of the day, listed here per agent (HDT's are HDTConfig.paper(), tests/test_benchmark.py
# checks). A record that leaves a field out is read as having run with the value below, so old
# records keep their identity while new runs name every field, and a changed library default
# gives a new identity. A field added to a config later goes here too, with the value that does
# what the code did before the field existed. Never change a value here: it is history.
hdt: {batch_size: 64, context_length: 20, learning_rate: 0.0001, weight_decay: 0.0001,
  warmup_steps: 10000, decay_steps: null, grad_clip: 0.25, sampling: length, max_timestep: null,
  ema_decay: 0.0, embed_dim: 128, n_layers: 3, n_heads: 1, dropout: 0.1, past_actions: keep,
  action_dropout: 0.0, timestep_mode: episode, use_returns: false, target_return: max,
  rtg_scale: null, subgoal_method: reward_rate, subgoal_options: {}, high_level_steps: all,
  relative_subgoal: false, subgoal_dims: null, rest_dims: null, goal_dims: null, goal: null,
  snap_to_goal: false, past_subgoals: keep, high_level_returns: false,
  high_level_top_share: 1.0}
dt: {batch_size: 64, context_length: 20, learning_rate: 0.0001, weight_decay: 0.0001,
  warmup_steps: 10000, decay_steps: null, grad_clip: 0.25, sampling: length, max_timestep: null,
  ema_decay: 0.0, embed_dim: 128, n_layers: 3, n_heads: 1, dropout: 0.1, past_actions: keep,
  action_dropout: 0.0, timestep_mode: episode, use_returns: true, target_return: max,
  rtg_scale: null}
bc: {batch_size: 64, context_length: 1, learning_rate: 0.0001, weight_decay: 0.0001,
  warmup_steps: 0, decay_steps: null, grad_clip: 0.25, sampling: length, max_timestep: null,
  ema_decay: 0.0, hidden_size: 256, dropout: 0.1}
