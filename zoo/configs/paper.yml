# The HDT paper's numbers (Correia & Alexandre; best evaluation over 100k steps) for the tasks
# the zoo's datasets mirror, read by hdt_agent.zoo.report's tables (yaml.safe_load).
#   tasks:  our dataset id -> the paper's task name
#   data:   the paper's data (D4RL's files), average episode length and return (its Table 3)
#   tables: title, columns (algorithm -> column header) and the paper's value per task
tasks:
  hdt/pointmaze/medium-v0: Maze 2D medium
  hdt/hopper/medium-v0: Hopper medium
  hdt/halfcheetah/medium-v0: Half-Cheetah medium
  hdt/walker2d/medium-v0: Walker 2D medium
  hdt/ant/medium-v0: Ant medium
  hdt/kitchen/complete-v0: Kitchen complete
  D4RL/kitchen/complete-v2: Kitchen complete
  hdt/door/human-v0: Door human
  D4RL/door/human-v2: Door human
  hdt/hammer/human-v0: Hammer human
  D4RL/hammer/human-v2: Hammer human
  hdt/pen/human-v0: Pen human
  D4RL/pen/human-v2: Pen human
  hdt/relocate/human-v0: Relocate human
  D4RL/relocate/human-v2: Relocate human
data:
  Maze 2D medium: [168, 4]
  Hopper medium: [457, 1422]
  Half-Cheetah medium: [1000, 4770]
  Walker 2D medium: [840, 2852]
  Ant medium: [832, 3051]
  Kitchen complete: [194, 325]
  Door human: [269, 796]
  Hammer human: [452, 3072]
  Pen human: [200, 6326]
  Relocate human: [398, 3674]
tables:
  - title: "Table 3: HDT against DT and BC"
    columns: {hdt: HDT, dt: DT, bc: BC}
    paper:
      Maze 2D medium: {hdt: 188, dt: 68, bc: 37}
      Hopper medium: {hdt: 3071, dt: 2557, bc: 1969}
      Half-Cheetah medium: {hdt: 5205, dt: 5095, bc: 5198}
      Walker 2D medium: {hdt: 3879, dt: 3711, bc: 3723}
      Ant medium: {hdt: 3993, dt: 3943, bc: 3952}
      Kitchen complete: {hdt: 2.6, dt: 2.5, bc: 0.8}
      Door human: {hdt: 338, dt: 459, bc: 363}
      Hammer human: {hdt: 3115, dt: -68, bc: 50}
      Pen human: {hdt: 3897, dt: 3606, bc: 867}
      Relocate human: {hdt: 35, dt: 35, bc: 232}
  - title: "Table 1: does DT rely on desired returns?"
    columns: {dt: "DT, best return", dt-half: "DT, half", dt-10000: "DT, 10000",
              dt-noreturn: DT w/o returns}
    paper:
      Hopper medium: {dt: 2557, dt-half: 2303, dt-10000: 2036, dt-noreturn: 300}
      Half-Cheetah medium: {dt: 5092, dt-half: 5095, dt-10000: 4953, dt-noreturn: 47}
      Walker 2D medium: {dt: 3711, dt-half: 3619, dt-10000: 3100, dt-noreturn: 149}
      # Kitchen's desired returns were 4 and 2 (tasks), not the data's best and half.
      Kitchen complete: {dt: 2.5, dt-half: 2.4, dt-10000: 2.1, dt-noreturn: 1.0}
  - title: "Table 2: does HDT replace desired returns?"
    columns: {hdt: HDT, hdt-rtg: HDT with desired returns (best)}
    paper:
      Hopper medium: {hdt: 3071, hdt-rtg: 1198}
      Half-Cheetah medium: {hdt: 5205, hdt-rtg: 5002}
      Walker 2D medium: {hdt: 3879, hdt-rtg: 3516}
      Kitchen complete: {hdt: 2.6, hdt-rtg: 1.4}
  - title: Sub-goal selector ablation (not in the paper)
    columns: {hdt: reward rate (paper), hdt-fixed: fixed horizon, hdt-final: final state}
    paper: {}
