# @package _global_
# The base of make paper's 12k-frame grids (an experiment's defaults list names it: - /grid/base_12k)
collector:
  total_frames: 12000   # RL frames after pre-training: the paper grids' budget
eval:
  pretrained: true      # eval_pretrained.json: the policy before RL (as every 12k-frame grid: copies stay copies)
