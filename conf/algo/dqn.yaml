# @package _global_
# DQN baseline (Mnih et al. 2015) on the same training graph as R-SAC: a greedy Q-value actor with
# epsilon-greedy exploration, a delayed target network and TD(0) targets max_a Q_target(s', a).
# DQN acts on headings, so this also selects the discrete env (env.action=discrete, env.num_headings
# headings) and, like algo=sac, the plain MLP (model=mlp): the paper's baselines are plain networks.
# The shared keys mean what they mean in rsac.yaml (Table 1 values); n-step, PER and expert data are
# off by default and can be switched on by the same keys.
defaults:
  - /schema/dqn@algo      # the typed schema (rsac_rl.configs.DQNConfig)
  - override /model: mlp
  - _self_
env:
  action: discrete
algo:
  name: dqn                # dqn | d3qn (dueling double DQN, conf/algo/d3qn.yaml)
  double: false            # double DQN target: Q_target(s', argmax_a Q_online(s', a))
  dueling: false           # dueling head Q = V + A - mean(A) (models.residual.DuelingQNet)
  n_step: 1                # multi-step TD (1 = single-step)
  gamma: 0.99              # discount
  batch_size: 128          # learner batch
  buffer_size: 100000      # replay capacity in transitions
  lr: 5.0e-4               # Adam learning rate of the Q-network
  prioritized: false       # prioritized replay (priorities from |TD error|)
  per_alpha: 0.6           # PER priority exponent (was algo.alpha)
  per_beta: 0.4            # PER importance-sampling exponent, annealed to 1 over training (was algo.beta)
  utd_ratio: 0.25          # gradient updates per collected robot-step
  target_update: 0.005     # SoftUpdate tau of the target network (used when hard_update_interval is null)
  hard_update_interval: null  # copy the Q-network to the target every this many updates (HardUpdate) instead
  grad_clip: 10.0          # max gradient norm (null = off)
  fused: true              # fused Adam kernel (~3x faster than multi-tensor on CPU); false = multi-tensor Adam
  compile: false           # torch.compile the loss (forward + backward; ~50 s compile, then ~10 % faster)
  prefetch: null           # replay batches sampled ahead in background threads (null = off)
  shield: false            # collect with the safety shield (rsac_rl/safety; random warm-up frames too): the
                           # buffer holds the executed (shielded) action; eval.shield is its own key
  loss_function: l2        # l2 | smooth_l1 (Huber) | l1 on the TD error
  eps_init: 1.0            # epsilon-greedy exploration: epsilon at the first frame ...
  eps_end: 0.05            # ... annealed linearly to this ...
  eps_annealing_frames: 10000  # ... over this many collected robot-steps (then held)
  expert_pretrain: false   # pre-train the Q-network on expert experience (large-margin + MC regression)
  pretrain_steps: 3000     # gradient steps of that pre-training
  margin: 0.8              # large-margin loss (DQfD): non-expert headings must score this much lower
  expert_ratio: 0.0        # share of each RL batch drawn from the expert demonstrations (0 = none)
