# Optuna search space of `python -m hdt_agent.zoo tune --algo hdt*` (rl-zoo3 style). Each entry
# is one hyper-parameter: `float` or `int` with `low`, `high` and optional `log` (or `step`), or
# `categorical` with `choices`. Values not searched come from hdt.yml's entry for the dataset.
learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
warmup_steps: {type: categorical, choices: [100, 200, 500, 1000]}
embed_dim: {type: categorical, choices: [32, 64, 128]}
n_layers: {type: int, low: 1, high: 4}
context_length: {type: categorical, choices: [5, 10, 20]}
dropout: {type: float, low: 0.0, high: 0.2}
batch_size: {type: categorical, choices: [32, 64, 128]}
# Acting with a moving average of the weights, off or with mean age ~100 or up to ~1,000 steps
# (a tenth of the steps made until then: hdt_agent.averaging).
ema_decay: {type: categorical, choices: [0.0, 0.99, 0.999]}
# Options that exist for one dataset only.
datasets:
  hdt/pointmaze/medium-v0:
    # Steps ahead of the hindsight label where no reward lies ahead (the hand-picked 25).
    subgoal_options.fallback: {type: categorical, choices: [10, 25, 50, 100]}
  hdt/hopper/medium-v0:
    # Steps ahead of the fixed-horizon label (the entry's 10).
    subgoal_options.horizon: {type: categorical, choices: [5, 10, 25, 50]}
