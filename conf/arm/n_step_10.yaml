# @package _global_
# Arm "n = 10": ten-step TD targets (the n-step grid's longest; Full uses n = 5, w/o multi-step n = 1).
arm: n_step=10   # tag: rsac-report groups runs by (experiment, arm); the nstep grid's arms are named alike
algo:
  n_step: 10
