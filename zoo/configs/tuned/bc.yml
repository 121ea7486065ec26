# Written by `python -m hdt_agent.zoo tune --write-config`: the best trial of a study per dataset
# (or its provenance's `written_trial`), read over the hand-written entry of ../bc.yml.
hdt/pointmaze/medium-v0:
  hyperparameters:
    batch_size: 256
    dropout: 0.050673767263501306
    ema_decay: 0.999
    hidden_size: 256
    learning_rate: 0.001227192420155874
  provenance:
    best_trial: 12
    budget: 5000
    command: python -m hdt_agent.zoo tune --algo bc --dataset pointmaze-medium --trials
      12 --budget 5000 --eval-freq 1000 --eval-episodes 30 --n-jobs 2 --root logs/tune_bc
      --write-config
    objective: 34.411
    objective_is: mean return of the evaluations in the second half
    study: bc_hdt_pointmaze_medium-v0
    trials:
      complete: 10
      pruned: 3
