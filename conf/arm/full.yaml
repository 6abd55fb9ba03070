# @package _global_
# Ablation arm "Full" (Table 7): R-SAC with all three mechanisms (the algo=rsac defaults).
arm: full   # tag: rsac-report groups runs by (experiment, arm)
