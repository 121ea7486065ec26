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
