# @package _global_
# Ablation arm "w/o Residual-like Network": a plain MLP of the same width and depth.
arm: no_residual   # tag: rsac-report groups runs by (experiment, arm)
model:
  residual: false
