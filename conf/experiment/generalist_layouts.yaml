# @package _global_
# Beyond the paper: one R-SAC policy for fields it has never seen. Every training episode draws a field
# (8 random rectangles, 30-120 units a side) from the training seed range, a random start and a random
# target; the policy sees only its lidar, its position and the vector to the target, so it cannot memorise
# one map. Evaluation: 500 random start/target pairs on held-out fields (a disjoint seed range).
# The paper map zero-shot: rsac-eval checkpoint=<run>/checkpoints/last.pt +experiment=generalist_layouts
#   +eval.env.layout=paper eval.targets='[[500,500],[600,600],[400,400],[600,100],[200,400],[300,500],[600,300]]'
# Run: rsac-train +experiment=generalist_layouts
experiment: generalist_layouts   # tag: rsac-report groups runs by (experiment, arm)
arm: ${algo.name}   # one arm (rsac)
env:
  layout: random
  layout_seeds: [0, 100000]        # training fields
  start: random
  target: random
  edge_target_prob: 0.15
expert:
  frames: 200000
  num_envs: 512
  dagger_rounds: 2        # the BC actor drives twice more, the expert labels where it goes (600k frames)
  dagger_steps: 10000
algo:
  pretrain_steps: 10000   # BC before DAgger, and the MC critic pre-training
  pretrain_batch_size: 512
  pretrain_cosine: true
  pretrain_lr: 1.0e-3
  buffer_size: 200000
collector:
  total_frames: 20000
eval:
  env:
    layout_seeds: [1000000, 1010000]  # held-out fields: never drawn in training
  targets: [random]
  random_episodes: 500
