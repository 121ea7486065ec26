# Written by `python -m hdt_agent.zoo tune --write-config`: the best trial of a study per dataset,
# read over the hand-written entry of ../hdt.yml.
hdt/pointmaze/medium-v0:
  hyperparameters:
    batch_size: 64
    context_length: 5
    dropout: 0.0631031262012126
    ema_decay: 0.99
    embed_dim: 64
    learning_rate: 0.0010535240415908067
    n_layers: 2
    subgoal_options.fallback: 25
    warmup_steps: 200
  provenance:
    best_trial: 3
    budget: 5000
    command: python -m hdt_agent.zoo tune --algo hdt --dataset pointmaze-medium --trials
      12 --budget 5000 --eval-freq 1000 --eval-episodes 30 --n-jobs 2 --root logs/tune
      --write-config
    objective: 290.656
    objective_is: mean return of the evaluations in the second half
    study: hdt_hdt_pointmaze_medium-v0
    trials:
      complete: 4
      pruned: 8
