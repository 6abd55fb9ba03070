# Plain SAC: the same code path as R-SAC with the three mechanisms switched off by config keys.
defaults:
  - rsac
  - _self_
name: sac
n_step: 1
prioritized: false
expert_pretrain: false
expert_ratio: 0.0
bc_weight: 0.0
