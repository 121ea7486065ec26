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
