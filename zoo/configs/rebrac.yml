# ReBRAC (zoo/peers.py: d3rlpy's) per zoo dataset. `default` is d3rlpy's D4RL reproduction
# (reproductions/offline/rebrac.py): three 256-unit layers, layer norm in the critics, batch
# 1024, rates 1e-3, standardised states; the BC weights (actor_beta, critic_beta) are the
# paper's per dataset where it has the task, else that script's fallback of 0.01 and 0.01.
# The budgets give every peer the wall-clock of HDT's training run.
# why: zoo/results/peers/README.md#the-budget
default:
  total_steps: 100000
  eval_freq: 1000
  eval_episodes: 100

hdt/pointmaze/umaze-v0: &rebrac_maze
  total_steps: 2500
  eval_freq: 500
  eval_episodes: 50
hdt/pointmaze/medium-v0:
  <<: *rebrac_maze
  total_steps: 2500
  eval_freq: 500
hdt/pointmaze/large-v0:
  <<: *rebrac_maze
  total_steps: 2500
  eval_freq: 500

hdt/halfcheetah/medium-v0: &rebrac_locomotion
  actor_beta: 0.001
  critic_beta: 0.01
  total_steps: 3000
  eval_freq: 1000
  eval_episodes: 20
hdt/hopper/medium-v0: &rebrac_hopper
  <<: *rebrac_locomotion
  actor_beta: 0.01
  critic_beta: 0.001
  total_steps: 1200
  eval_freq: 400
hdt/walker2d/medium-v0: &rebrac_walker2d
  <<: *rebrac_locomotion
  actor_beta: 0.05
  critic_beta: 0.1
  total_steps: 4800
  eval_freq: 800
hdt/ant/medium-v0: &rebrac_ant
  <<: *rebrac_locomotion
  actor_beta: 0.01
  critic_beta: 0.01
  total_steps: 2700
  eval_freq: 900
# The second medium sets, the replay sets and the medium-expert sets (issues 44, 48): each
# task's medium entry (without one a set would run the 100k-step default).
hdt/hopper/medium-b-v0: *rebrac_hopper
hdt/hopper/medium-c-v0: *rebrac_hopper
hdt/hopper/medium-d-v0: *rebrac_hopper
hdt/hopper/medium-replay-v0: *rebrac_hopper
hdt/hopper/medium-expert-v0: *rebrac_hopper
hdt/walker2d/medium-b-v0: *rebrac_walker2d
hdt/walker2d/medium-replay-v0: *rebrac_walker2d
hdt/walker2d/medium-expert-v0: *rebrac_walker2d
hdt/halfcheetah/medium-b-v0: *rebrac_locomotion
hdt/halfcheetah/medium-replay-v0: *rebrac_locomotion
hdt/halfcheetah/medium-expert-v0: *rebrac_locomotion
hdt/ant/medium-b-v0: *rebrac_ant
hdt/ant/medium-replay-v0: *rebrac_ant
hdt/ant/medium-expert-v0: *rebrac_ant

hdt/kitchen/complete-v0: &rebrac_kitchen
  total_steps: 4200
  eval_freq: 700
  eval_episodes: 20
D4RL/kitchen/complete-v2: *rebrac_kitchen
hdt/door/human-v0: &rebrac_adroit
  <<: *rebrac_kitchen
  total_steps: 3000
  eval_freq: 500
hdt/hammer/human-v0: *rebrac_adroit
hdt/pen/human-v0: *rebrac_adroit
hdt/relocate/human-v0: *rebrac_adroit
