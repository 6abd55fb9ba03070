# @package _global_
# Plain SAC: the same code path as R-SAC with the three mechanisms switched off by config keys
# (plain MLP via the model group, no expert experience, single-step TD, uniform replay).
defaults:
  - /algo/rsac@algo
  - override /model: mlp
  - _self_
algo:
  name: sac
  n_step: 1
  prioritized: false
  expert_pretrain: false
  expert_ratio: 0.0
  bc_weight: 0.0
