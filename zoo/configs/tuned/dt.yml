# Written by `python -m hdt_agent.zoo tune --write-config`: the best trial of a study per dataset
# (or its provenance's `written_trial`), read over the hand-written entry of ../dt.yml.
hdt/pointmaze/medium-v0:
  hyperparameters:
    batch_size: 128
    context_length: 10
    dropout: 0.021471613884553854
    ema_decay: 0.99
    embed_dim: 64
    learning_rate: 0.0005788739085962111
    n_layers: 3
    warmup_steps: 200
  provenance:
    best_trial: 9
    budget: 5000
    command: python -m hdt_agent.zoo tune --algo dt --dataset pointmaze-medium --trials
      12 --budget 5000 --eval-freq 1000 --eval-episodes 30 --n-jobs 2 --root logs/tune_dt
      --write-config --trial 3
    objective: 52.956
    objective_is: mean return of the evaluations in the second half
    study: dt_hdt_pointmaze_medium-v0
    trials:
      complete: 8
      pruned: 5
    written_objective: 52.167
    written_trial: 3
