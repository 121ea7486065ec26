# Optuna search space of `python -m hdt_agent.zoo tune --algo dt*`; the format is hdt.yml's.
learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
warmup_steps: {type: categorical, choices: [100, 200, 500, 1000]}
embed_dim: {type: categorical, choices: [32, 64, 128]}
n_layers: {type: int, low: 1, high: 4}
context_length: {type: categorical, choices: [5, 10, 20]}
dropout: {type: float, low: 0.0, high: 0.2}
batch_size: {type: categorical, choices: [32, 64, 128]}
ema_decay: {type: categorical, choices: [0.0, 0.99, 0.999]}
# Options that exist for one dataset only.
datasets:
  hdt/hopper/medium-v0:
    # The desired return: the data's best, half of it, and returns between the data's mean and
    # the paper's HDT (paper.yml).
    # why: zoo/results/tuning/hopper/README.md#why-the-entries-are-set-as-they-are
    target_return: {type: categorical, choices: [max, half, 1500, 2500, 3500]}
