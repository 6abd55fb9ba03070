# @package _global_
# Ablation arm "Full" (Table 7): R-SAC with all three mechanisms (the algo=rsac defaults).
arm: full
