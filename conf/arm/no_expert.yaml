# @package _global_
# Ablation arm "w/o Expert Experience": no pre-training, no demos in the replay stream, no BC term.
arm: no_expert   # tag: rsac-report groups runs by (experiment, arm)
algo:
  expert_pretrain: false
  expert_ratio: 0.0
  bc_weight: 0.0
collector:
  init_random_frames: 2048   # without demonstrations the policy starts from random exploration
