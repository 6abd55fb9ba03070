# @package _global_
# Ablation arm "w/o Multi-step TD-error": single-step TD targets.
arm: no_multistep   # tag: rsac-report groups runs by (experiment, arm)
algo:
  n_step: 1
