# Behaviour policies for the locomotion datasets, read by
# `python -m hdt_agent.zoo.behaviour train ENV`. `default` holds SB3's own defaults plus the
# zoo's run settings; an env's entry lists only what differs, each with the reason.
# `hyperparams` go to the SB3 algorithm unchanged, except `policy_kwargs.activation_fn`, a name
# (tanh, relu, ...). The merge is shallow: an env's `hyperparams` block replaces the default
# one whole.
# why: zoo/README.md#why-behaviouryml-is-set-as-it-is
default:
  algo: PPO  # only PPO fits the budget on these CPUs: SAC steps the env far more slowly
  seed: 0
  # 8 envs x 256 steps keep SB3's 2,048 samples per update, but batch the policy calls of the
  # roll-outs: faster than one env x 2,048 steps.
  n_envs: 8
  # rl-zoo3's MuJoCo default: PPO without observation normalisation learns far more slowly.
  normalize: {norm_obs: true, norm_reward: true}
  # One full run per env; its snapshots give both the medium and the expert policy.
  timesteps: 1000000
  eval_freq: 25000        # a snapshot (small files) + a 10-episode evaluation every 25k steps
  eval_episodes: 10
  final_eval_episodes: 100  # the recorded return of each exported policy
  hyperparams:
    n_steps: 256

# `medium_return`: the return a medium policy is stopped at, the HDT paper's average episode
# return of D4RL's medium data for the env (its Table 4), so that "medium" here means what it
# means in the paper.
# `d4rl_expert_return`: D4RL's reference expert score, the `ref_max_score` of an env without a
# zoo expert.
Hopper-v5:
  d4rl_expert_return: 3234
  medium_return: 1422

HalfCheetah-v5:
  d4rl_expert_return: 12135
  medium_return: 4770
  # A medium HalfCheetah needs rl-zoo3's tuned PPO (these are its HalfCheetah-v3 entry's values):
  # with SB3's defaults PPO plateaus below the medium return.
  n_envs: 1
  hyperparams:
    batch_size: 64
    n_steps: 512
    gamma: 0.98
    learning_rate: 2.0633e-05
    ent_coef: 0.000401762
    clip_range: 0.1
    n_epochs: 20
    gae_lambda: 0.92
    max_grad_norm: 0.8
    vf_coef: 0.58096
    policy_kwargs:
      log_std_init: -2
      ortho_init: false
      activation_fn: relu
      net_arch: {pi: [256, 256], vf: [256, 256]}

Walker2d-v5:
  d4rl_expert_return: 4592
  medium_return: 2852

Ant-v5:
  d4rl_expert_return: 3879
  medium_return: 3051
  hyperparams:
    n_steps: 256
    policy_kwargs:
      # Ant pays 0.5 * |a|^2 per step over 8 joints: SB3's initial std of 1 costs more than the
      # healthy reward earns, so PPO first spends its budget shrinking the noise. rl-zoo3 starts
      # its tuned Ant (AntBulletEnv) at log-std -1 for the same reason.
      log_std_init: -1

# CartPole (Discrete(2) actions), the first discrete task a new user tries: rl-zoo3's tuned PPO
# for CartPole-v1, its values written out (`lin_X`: linear from X to 0 over the run, as
# rl-zoo3 writes them), without observation normalisation (rl-zoo3 has none here).
# `medium_return`: half of CartPole-v1's 500-step cap; `d4rl_expert_return`: the cap itself
# (D4RL has no CartPole).
CartPole-v1:
  d4rl_expert_return: 500
  medium_return: 250
  normalize: null
  timesteps: 100000
  eval_freq: 10000
  hyperparams:
    n_steps: 32
    batch_size: 256
    gae_lambda: 0.8
    gamma: 0.98
    n_epochs: 20
    ent_coef: 0.0
    learning_rate: lin_0.001
    clip_range: lin_0.2
