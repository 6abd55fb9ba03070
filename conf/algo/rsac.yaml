# R-SAC (the paper's method): residual-like networks (model group), offline expert experience,
# multi-step TD targets and prioritized replay. Table 1 defaults: batch 128, buffer 2e4, gamma 0.99, lr 5e-4.
defaults:
  - /schema/sac@_here_   # the typed schema (rsac_rl.configs.SACConfig)
  - _self_
name: rsac               # rsac | sac (dqn | d3qn: conf/algo/dqn.yaml, d3qn.yaml)
n_step: 5                # multi-step TD (1 = single-step)
gamma: 0.99              # discount
batch_size: 128          # learner batch
buffer_size: 100000      # replay capacity in transitions (Table 1: 2e4; larger keeps the demos in the buffer)
lr: 5.0e-4               # Adam learning rate (actor, critic, temperature)
prioritized: true        # prioritized replay (priorities from |TD error|)
per_alpha: 0.6           # PER priority exponent (was algo.alpha)
per_beta: 0.4            # PER importance-sampling exponent, annealed to 1 over training (was algo.beta)
expert_pretrain: true    # supervised pre-training of actor and critic on expert experience (Section 3.2)
pretrain_steps: 3000     # gradient steps of pre-training
pretrain_batch_size: null  # batch of pre-training (null = batch_size)
pretrain_lr: null        # learning rate of pre-training (null = lr)
pretrain_cosine: false   # pre-training learning rate decays to 0 on a cosine
pretrain_parallel: true  # the critics' MC pre-training runs in a second thread beside the actor's BC (same
                         # numbers; without DAgger rounds): uses a second core (false = one after the other)
parallel_update: false   # continuous SAC: each RL update's critic half (target, critic loss, its backward) in a
                         # second thread beside the actor's half: the same numbers, bit for bit (sac_parallel.py);
                         # pays only with a free second core (none on a shared box or a one-core grid job: one
                         # thread is the default); not with compile=true
expert_ratio: 0.5        # share of each RL batch drawn from the expert demonstrations (0 = none)
bc_weight: 0.4           # BC term kept in the actor loss during RL, in units of mean|Q| (TD3+BC; 0 = pure SAC)
bc_online: false         # DAgger during RL: the expert labels every collected state, the BC term covers them too
progress_reward: euclidean  # online rows' progress term: euclidean (the env's) | geodesic (along the labelling
                         # planner's path, with bc_online: a detour to a gate is not penalised; issue #28)
utd_ratio: 0.25          # gradient updates per collected robot-step
target_update: 0.005     # SoftUpdate tau of the target critics
alpha_init: 0.05         # initial SAC temperature
target_entropy: auto     # auto = -action_dim (continuous); discrete uses target_entropy_weight
target_entropy_weight: 0.6  # discrete SAC: target entropy = weight * log(num_actions)
grad_clip: 10.0          # max gradient norm (null = off)
fused: true              # fused Adam kernel (~3x faster than multi-tensor on CPU); false = multi-tensor Adam
compile: false           # torch.compile the loss (forward + backward; ~50 s compile, then ~10 % faster)
prefetch: null           # replay batches sampled ahead in background threads (null = off)
shield: false            # collect with the safety shield (rsac_rl/safety; random warm-up frames too): the
                         # buffer holds the executed (shielded) action; eval.shield is its own key
