# @package _global_
# Ablation arm "w/o Multi-step TD-error": single-step TD targets.
arm: no_multistep
algo:
  n_step: 1
