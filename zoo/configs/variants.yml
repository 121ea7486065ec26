# Every algorithm the zoo runs (`hdt-zoo algos` lists them). Each entry names
#   base:      the agent family, hdt, dt, bc or a peer (iql, td3bc, rebrac, cql): its class
#              and its config file <base>.yml,
#              whose entry for the dataset the run starts from;
#   overrides: hyper-parameters put over that entry (a dotted key sets one field of a dict
#              option: `subgoal_options.fallback: 25` keeps the other subgoal_options);
#   why:       one line;
#   results:   the folder whose table measured it (none for the three bases).
#   entry:     false to start from the agent's own defaults, not the dataset's entry (the
#              budget stays the entry's): what `HDTAgent(dataset)` gives.
#   budget:    budget keys (total_steps, eval_freq, eval_episodes, checkpoint_freq,
#              eval_context_keep) put over the entry's: the same agent trained longer.
# Read with yaml.safe_load by hdt_agent.zoo.variants, which checks every key and option.
#   datasets:  per dataset id, what its entry said when the variant was measured, put over
#              today's entry before the overrides (the Medium and Large entry before the
#              goal-conditioned high level: maze_entry_1218 below).
# Overrides are relative to the entry of today: a variant measured against an older entry pins
# what has changed since (POSITIONS below). Retired variants are in git history.

hdt:
  base: hdt
  why: the zoo's entry for the dataset (zoo/configs/hdt.yml)
hdt-paper:
  base: hdt
  why: the paper's HDT as its authors describe it, on the entry's budget and model
  results: zoo/results/hierarchy/paper
  overrides: {subgoal_method: reward_rate, subgoal_options: {}, high_level_steps: all,
              past_actions: keep, action_dropout: 0.0, relative_subgoal: false,
              subgoal_dims: null, timestep_mode: episode, goal_dims: null,
              past_subgoals: keep, snap_to_goal: false, high_level_top_share: 1.0}

# Hopper's entry until 2026-12-24, before the better-episode high level and the weight average
# (issue 48): the pin below is what that entry said on every Hopper set, for the variants
# measured against it.
hdt-hopper-1223:
  base: hdt
  why: "Hopper's entry until 2026-12-24: the high level from every episode, the trained weights"
  results: zoo/results/heldout
  datasets: &hopper_entry_1224
    hdt/hopper/medium-v0: &hopper_1223 {high_level_top_share: 1.0, ema_decay: 0.0}
    hdt/hopper/medium-b-v0: *hopper_1223
    hdt/hopper/medium-c-v0: *hopper_1223
    hdt/hopper/medium-d-v0: *hopper_1223
    hdt/hopper/medium-replay-v0: *hopper_1223
    hdt/hopper/medium-expert-v0: *hopper_1223

# The steps from the paper's HDT to the maze entry, with the episode's final state as the
# label where no reward lies ahead: hindsight labels, a reward-only high level and window
# timesteps, sub-goals whole and absolute; then with the past actions kept.
hdt-hindsight:
  base: hdt
  why: hindsight labels and a reward-only high level, sub-goals whole and absolute
  results: zoo/results/hierarchy/ladder
  overrides: &final {subgoal_method: reward_rate_hindsight, subgoal_options: {fallback: final},
                     relative_subgoal: false, subgoal_dims: null}
  datasets: &maze_entry_1218
    hdt/pointmaze/large-v0: &reward_maze
      {subgoal_method: reward_rate_hindsight, subgoal_options: {fallback: 25},
       high_level_steps: rewarded, goal_dims: null, past_subgoals: keep,
       snap_to_goal: false}
    hdt/pointmaze/medium-v0: {<<: *reward_maze, subgoal_options: {fallback: final}}
hdt-hindsight-keep:
  base: hdt
  why: hdt-hindsight with the past actions kept in the context
  results: zoo/results/hierarchy/ladder
  overrides: {<<: *final, past_actions: keep}
  datasets: *maze_entry_1218
hdt-final-label:
  base: hdt
  why: the episode's final state as the label where no reward lies ahead (Medium's own)
  results: zoo/results/hierarchy/final-rest
  overrides: {subgoal_method: reward_rate_hindsight, subgoal_options: {fallback: final}}
  datasets: *maze_entry_1218

# Learning-rate schedules and weight averages.
hdt-decay:
  base: hdt
  why: the learning rate decayed to a tenth over 20k steps
  results: zoo/results/hierarchy/decay
  overrides: {decay_steps: 20000}
  datasets: *maze_entry_1218
hdt-decay-5k:
  base: hdt
  why: the same decay over the mazes' 5k-step budget (Large's trained weights end low)
  results: zoo/results/hierarchy/large
  overrides: {decay_steps: 5000}
  datasets: *maze_entry_1218
hdt-ema:
  base: hdt
  why: acting with a moving average of the weights (mean age a tenth of the steps, up to 1,000)
  results: zoo/results/hierarchy/h25
  overrides: {ema_decay: 0.999}
  datasets: {<<: [*maze_entry_1218, *hopper_entry_1224]}
# A steady HDT on Hopper (issue 48): its entry acts with the trained weights, and evaluations
# swing between checkpoints. One change each, chosen on Hopper medium, reported on medium-b.
hdt-ema99:
  base: hdt
  why: "acting with a moving average of the weights over about 100 steps, as DT's Hopper entry"
  results: zoo/results/heldout
  overrides: {ema_decay: 0.99}
  datasets: *hopper_entry_1224
hdt-decay-3k:
  base: hdt
  why: the learning rate decayed to a tenth over the locomotion entries' 3k-step budget
  results: zoo/results/heldout
  overrides: {decay_steps: 3000}
  datasets: *hopper_entry_1224
hdt-ema99-decay-3k:
  base: hdt
  why: "hdt-ema99 with hdt-decay-3k's learning rate: the two steadying changes together"
  results: zoo/results/heldout
  overrides: {ema_decay: 0.99, decay_steps: 3000}
  datasets: *hopper_entry_1224
hdt-top25-ema:
  base: hdt
  why: "hdt-top25's high level (the best quarter of the episodes) acting as hdt-ema does"
  results: zoo/results/heldout
  overrides: {high_level_top_share: 0.25, ema_decay: 0.999}
# hdt-top25-ema's average lags a set whose return still rises at 3k (Hopper medium-c): one
# change each to it, chosen on Hopper medium, confirmed on medium-d.
hdt-top25-ema995:
  base: hdt
  why: "hdt-top25-ema with an average whose age stops at 200 steps (from step 1,790): less lag"
  results: zoo/results/heldout
  overrides: {high_level_top_share: 0.25, ema_decay: 0.995}
hdt-top25-ema-decay-3k:
  base: hdt
  why: "hdt-top25-ema with the learning rate decayed to a tenth over 3k steps: weights that settle"
  results: zoo/results/heldout
  overrides: {high_level_top_share: 0.25, ema_decay: 0.999, decay_steps: 3000}

# The low level's labels where no reward lies ahead, and how far ahead any label may lie.
hdt-future:
  base: hdt
  why: a random later state (hindsight "future") where no reward lies ahead
  results: zoo/results/hierarchy/labels
  overrides: {subgoal_options: {fallback: future}}
  datasets: *maze_entry_1218
hdt-h25:
  base: hdt
  why: the state 25 steps ahead where no reward lies ahead (UMaze's and Large's)
  results: zoo/results/hierarchy/h25
  overrides: {subgoal_options: {fallback: 25}}
  datasets: *maze_entry_1218
hdt-cap50:
  base: hdt
  why: every sub-goal at most 50 steps ahead (about a cell and a half)
  results: zoo/results/hierarchy/labels
  overrides: {subgoal_options: {max_steps: 50}}
  datasets: *maze_entry_1218
hdt-future-cap50:
  base: hdt
  why: hdt-future and hdt-cap50 together
  results: zoo/results/hierarchy/labels
  overrides: {subgoal_options: {fallback: future, max_steps: 50}}
  datasets: *maze_entry_1218
hdt-cap25:
  base: hdt
  why: labels where reward lies ahead capped at 25 steps, as those where none does (Large)
  results: zoo/results/hierarchy/large
  overrides: {subgoal_options.max_steps: 25}
  datasets: *maze_entry_1218
hdt-slide25:
  base: hdt
  why: hdt-cap25 not held, so every label is the state 25 steps on or the reward if nearer
  results: zoo/results/hierarchy/large
  overrides: &slide25 {subgoal_options.max_steps: 25, subgoal_options.hold: false}
  datasets: *maze_entry_1218
hdt-slide25-decay:
  base: hdt
  why: hdt-slide25 with the learning rate decayed over the 5k budget
  results: zoo/results/hierarchy/large
  overrides: {<<: *slide25, decay_steps: 5000}
  datasets: *maze_entry_1218

# A goal-conditioned high level (zoo/results/hierarchy/goal/): it sees a goal, its episode's final
# state in training and where the data's reward lies when acting, and learns from every step,
# so every episode teaches it the way; every label the state 25 steps on.
hdt-goal:
  base: hdt
  why: a high level conditioned on a goal (the episode's final state) that learns from every step
  results: zoo/results/hierarchy/goal
  overrides: {<<: &goal {goal_dims: [0, 1], subgoal_method: fixed_horizon,
                         subgoal_options: {horizon: 25}, high_level_steps: all},
              past_subgoals: keep, snap_to_goal: false}
hdt-goal-alone:
  base: hdt
  why: hdt-goal without its own past sub-goals in its context (states and goal only)
  results: zoo/results/hierarchy/goal
  overrides: {<<: *goal, past_subgoals: remove, snap_to_goal: false}
hdt-goal-snap:
  base: hdt
  why: hdt-goal-alone proposing the goal itself wherever it is nearer than its own proposal
  results: zoo/results/hierarchy/goal
  overrides: {<<: *goal, past_subgoals: remove, snap_to_goal: true}

# The tuned maze entry against what it replaced: positions as sub-goals 25 steps on (the maze
# entry before whole-state sub-goals at rest), the hand-picked values (the Medium study's
# trial 0), and the tuned entry with one value put back.
hdt-positions:
  base: hdt
  why: the position alone as the sub-goal, labels 25 steps ahead where no reward lies ahead
  results: zoo/results/tuning
  overrides: &positions {subgoal_dims: [0, 1], rest_dims: null, subgoal_options.fallback: 25}
  datasets: *maze_entry_1218
hdt-hand-picked:
  base: hdt
  why: the maze entry's hand-picked values, before the Medium study's best trial
  results: zoo/results/hierarchy/mazes
  overrides: {<<: *positions, learning_rate: 1.0e-3, warmup_steps: 200, embed_dim: 64,
              n_layers: 2, context_length: 20, dropout: 0.1, batch_size: 32, ema_decay: 0.0}
  datasets: *maze_entry_1218
hdt-context20:
  base: hdt
  why: hdt-positions with a 20-step context
  results: zoo/results/tuning/ablations-5k
  overrides: {<<: *positions, context_length: 20}
  datasets: *maze_entry_1218
hdt-no-ema:
  base: hdt
  why: hdt-positions acting with the trained weights
  results: zoo/results/tuning/ablations-5k
  overrides: {<<: *positions, ema_decay: 0.0}
  datasets: *maze_entry_1218
hdt-bf16:
  base: hdt
  why: hdt-positions trained and acting under bfloat16 autocast
  results: zoo/results/tuning/bf16-5k
  overrides: {<<: *positions, precision: bf16}
  datasets: *maze_entry_1218
hdt-velocity:
  base: hdt
  why: the whole state as the sub-goal's offset, labels 25 steps ahead
  results: zoo/results/hierarchy
  overrides: {subgoal_dims: null, rest_dims: null, subgoal_options.fallback: 25}
  datasets: *maze_entry_1218
hdt-velocity-rest:
  base: hdt
  why: hdt-velocity asked to arrive at the high level's positions at rest
  results: zoo/results/hierarchy/velocity-rest
  overrides: {subgoal_dims: null, rest_dims: [2, 3], subgoal_options.fallback: 25}
  datasets: *maze_entry_1218

# The paper's labels, Table 2 and the sub-goal selector ablation.
hdt-reward-rate:
  base: hdt
  why: the paper's reward-rate labels on an entry that labels otherwise (locomotion)
  results: zoo/results/locomotion
  overrides: {subgoal_method: reward_rate, subgoal_options: {}}
  # Hopper's entry before its study (measured against it).
  datasets: &hopper_entry_1218
    hdt/hopper/medium-v0: {n_layers: 2, context_length: 20, batch_size: 32,
                           learning_rate: 3.0e-4, dropout: 0.1, subgoal_options: {horizon: 10},
                           high_level_top_share: 1.0, ema_decay: 0.0}
hdt-rtg:
  base: hdt
  why: "Table 2: HDT with desired returns"
  results: zoo/results/locomotion/hopper
  overrides: {use_returns: true}
  datasets: *hopper_entry_1224
# Mixed-quality data (issue 44), two ways for the sub-goals to follow the better
# demonstrations while the low level stays return-free: the high level reads returns-to-go,
# asked for the best; or it learns from the best episodes only.
hdt-high-rtg:
  base: hdt
  why: "mixed data: sub-goals conditioned on the return to come (issue 44)"
  results: zoo/results/mixed
  overrides: {high_level_returns: true}
  datasets: *hopper_entry_1224
hdt-top25:
  base: hdt
  why: "mixed data: the high level learns from the best quarter of the episodes (issue 44)"
  results: zoo/results/mixed
  overrides: {high_level_top_share: 0.25}
  datasets: *hopper_entry_1224
hdt-top10:
  base: hdt
  why: "mixed data: the high level learns from the best tenth of the episodes (issue 44)"
  results: zoo/results/mixed
  overrides: {high_level_top_share: 0.1}
  datasets: *hopper_entry_1224
# Walker2d medium-expert: every learner flips between walking and falling from one checkpoint
# to the next; the best tenth acting with a weight average (Hopper's entry's 0.999) to steady it.
hdt-top10-ema:
  base: hdt
  why: "mixed data: hdt-top10 acting with a weight average (issue 44)"
  results: zoo/results/mixed
  overrides: &top10_ema {high_level_top_share: 0.1, ema_decay: 0.999}
# Its seed 2 ends at 892 while its low level walks with the medium or the expert policy's
# states as sub-goals (4,039, 4,798): the high level fails, and it leans on its own past
# proposals (shuffling them: loss 9.8x); without them in its context.
hdt-top10-ema-nopast:
  base: hdt
  why: "mixed data: hdt-top10-ema, the high level without its own past sub-goals (issue 44)"
  results: zoo/results/mixed
  overrides: {<<: *top10_ema, past_subgoals: remove}
# The medium entries' budgets over 2M transitions: on Hopper medium-expert HDT's finals still
# climbed at 3k steps (seed 1 of every variant), so the entry, and DT beside it, trained longer.
hdt-steps10k:
  base: hdt
  why: "mixed data: the entry trained for 10k steps (issue 44)"
  results: zoo/results/mixed
  budget: {total_steps: 10000}
dt-steps10k:
  base: dt
  why: "mixed data: DT's entry trained for 10k steps (issue 44)"
  results: zoo/results/mixed
  budget: {total_steps: 10000}
# The Hopper Optuna study's leads (zoo/results/tuning/hopper/): its two best trials label 5
# steps ahead; trial 3 also has a 1-layer model, a 10-step context and batches of 64.
hdt-h5:
  base: hdt
  why: labels 5 steps ahead, not 10 (the locomotion entry's)
  results: zoo/results/tuning/hopper
  overrides: {subgoal_options.horizon: 5}
  datasets: *hopper_entry_1218
hdt-trial3:
  base: hdt
  why: the Hopper study's best trial (trial 3), Hopper's entry since, on any entry
  results: zoo/results/tuning/hopper
  overrides: {subgoal_options.horizon: 5, n_layers: 1, context_length: 10, batch_size: 64,
              learning_rate: 2.5418685022113297e-4, dropout: 0.14464640302317863}
  datasets: *hopper_entry_1224
hdt-trial3-h10:
  base: hdt
  why: the Hopper study's trial 3 labelling 10 steps ahead (its model alone)
  results: zoo/results/tuning/hopper
  overrides: {subgoal_options.horizon: 10, n_layers: 1, context_length: 10, batch_size: 64,
              learning_rate: 2.5418685022113297e-4, dropout: 0.14464640302317863}
  datasets: *hopper_entry_1224
hdt-fixed:
  base: hdt
  why: the selector ablation, labels a fixed horizon ahead
  overrides: {subgoal_method: fixed_horizon, subgoal_options: {}}
hdt-final:
  base: hdt
  why: the selector ablation, the episode's final state as every label
  overrides: {subgoal_method: final, subgoal_options: {}}

# Table 1: DT's desired return.
dt:
  base: dt
  why: "the zoo's entry, desired return the dataset's best (Table 1's first column)"
  overrides: {target_return: max}
dt-trial3-model:
  base: dt
  why: DT with the model of HDT's best Hopper trial (the hierarchy's control)
  results: zoo/results/tuning/hopper
  overrides: {n_layers: 1, context_length: 10, batch_size: 64,
              learning_rate: 2.5418685022113297e-4, dropout: 0.14464640302317863}
  # DT's Hopper entry before its study (measured against it); ema_decay and target_return
  # at their defaults, which its records (tuning/hopper/runs/) do not name.
  datasets:
    hdt/hopper/medium-v0: {warmup_steps: 200, embed_dim: 64, ema_decay: 0.0,
                           target_return: max}
dt-trial6:
  base: dt
  why: the Hopper study's best trial (trial 6), Hopper's entry since, on any entry
  results: zoo/results/tuning/hopper
  overrides: {learning_rate: 1.1108403632850382e-3, warmup_steps: 500, embed_dim: 32,
              n_layers: 1, context_length: 10, dropout: 0.09745915757143722, batch_size: 128,
              ema_decay: 0.99, target_return: 3500}
dt-half:
  base: dt
  why: "Table 1: half of the dataset's best return as desired return"
  results: zoo/results/locomotion/hopper
  overrides: {target_return: half}
dt-10000:
  base: dt
  why: "Table 1: 10000 as desired return"
  results: zoo/results/locomotion/hopper
  overrides: {target_return: 10000}
dt-noreturn:
  base: dt
  why: "Table 1: DT without returns"
  results: zoo/results/locomotion/hopper
  overrides: {use_returns: false}

bc:
  base: bc
  why: the zoo's entry for the dataset (zoo/configs/bc.yml)
bc-trial6:
  base: bc
  why: the Hopper study's best trial (trial 6), Hopper's entry since, on any entry
  results: zoo/results/tuning/hopper
  overrides: {learning_rate: 1.505145935574016e-3, hidden_size: 128,
              dropout: 0.03802514656971636, batch_size: 256, ema_decay: 0.99}

# The offline RL methods users would pick instead (zoo/peers.py: d3rlpy's algorithms), each
# with its paper's settings per task family in its config file.
iql:
  base: iql
  why: "implicit Q-learning, d3rlpy's (zoo/configs/iql.yml)"
  results: zoo/results/peers
td3bc:
  base: td3bc
  why: "TD3+BC, d3rlpy's (zoo/configs/td3bc.yml)"
  results: zoo/results/peers
rebrac:
  base: rebrac
  why: "ReBRAC, d3rlpy's (zoo/configs/rebrac.yml)"
  results: zoo/results/peers
cql:
  base: cql
  why: "conservative Q-learning, d3rlpy's (zoo/configs/cql.yml)"
  results: zoo/results/peers

# Toward defaults that work without a config: one task family's recipe on the agent's own
# defaults, tried on the others (zoo/results/defaults/).
hdt-loco-recipe:
  base: hdt
  why: the locomotion entry's values on the agent's defaults, on any task
  results: zoo/results/defaults
  entry: false
  # Pinned to the agent's defaults of its runs (HDTConfig.paper()'s) where they changed.
  overrides: {embed_dim: 64, n_layers: 2, batch_size: 32, learning_rate: 3.0e-4,
              warmup_steps: 200, subgoal_method: fixed_horizon, subgoal_options: {horizon: 10},
              context_length: 20, ema_decay: 0.0, past_actions: keep, timestep_mode: episode,
              high_level_steps: all, relative_subgoal: false}
hdt-maze-recipe:
  base: hdt
  why: UMaze's entry without its state layout (rest_dims) on the agent's defaults, on any task
  results: zoo/results/defaults
  entry: false
  overrides: {embed_dim: 64, n_layers: 2, batch_size: 64, learning_rate: 1.0535240415908067e-3,
              warmup_steps: 200, dropout: 0.0631031262012126, context_length: 5,
              ema_decay: 0.99, subgoal_method: reward_rate_hindsight,
              high_level_steps: rewarded, subgoal_options: {fallback: 25},
              past_actions: remove, relative_subgoal: true, timestep_mode: window}
# The defaults table (zoo/results/defaults/table/RESULTS.md): what a user gets with no options,
# and with the paper's, at each entry's budget, beside the entry (`hdt`).
hdt-defaults:
  base: hdt
  why: HDTAgent(dataset) with no options (the agent's defaults), on the entry's budget
  results: zoo/results/defaults
  entry: false
hdt-paper-config:
  base: hdt
  why: HDTConfig.paper(), the paper's HDT value by value, on the entry's budget
  results: zoo/results/defaults
  entry: false
  overrides: {context_length: 20, learning_rate: 1.0e-4, warmup_steps: 10000, ema_decay: 0.0,
              embed_dim: 128, n_layers: 3, past_actions: keep, timestep_mode: episode,
              subgoal_method: reward_rate, high_level_steps: all, relative_subgoal: false}

# Adroit human (zoo/results/adroit/): the low level leans on its past actions (`zoo diagnose`),
# which could carry its own errors forward once it drifts off the demonstrated states.
hdt-no-past-actions:
  base: hdt
  why: the entry without past-action tokens, on the entry's budget
  results: zoo/results/adroit
  overrides: {past_actions: remove}
# The demonstrations' pace varies, so an episode's timestep says little of its phase; window
# timesteps count from the context's start.
hdt-window-timesteps:
  base: hdt
  why: the entry with window timesteps instead of the episode's, on the entry's budget
  results: zoo/results/adroit
  overrides: {timestep_mode: window}
