# Optuna search space of `python -m hdt_agent.zoo tune --algo bc`; the format is hdt.yml's.
learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
hidden_size: {type: categorical, choices: [64, 128, 256, 512]}
dropout: {type: float, low: 0.0, high: 0.2}
batch_size: {type: categorical, choices: [32, 64, 128, 256]}
ema_decay: {type: categorical, choices: [0.0, 0.99, 0.999]}
