# @package _global_
# Beyond the paper: one R-SAC policy for every start and target on the paper map. Expert demonstrations
# from many random start/target pairs, BC + MC pre-training, then RL on random targets.
# Evaluated on the 7 paper targets from (0, 0) and on 500 random start/target pairs.
# Run: rsac-train +experiment=generalist
experiment: generalist   # tag: rsac-report groups runs by (experiment, arm)
defaults:
  - /targets/paper7_random   # eval: the 7 paper targets from (0, 0) and 500 random pairs
arm: ${algo.name}   # one arm (rsac)
env:
  start: random
  target: random
  edge_target_prob: 0.15   # some targets on the boundary, like (600, 600) and (600, 100)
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
  bc_online: true         # DAgger during RL: 3 seeds from one pre-training, random pairs 61.8/98.6/93.8 % -> 99.6/98.8/98.4 %
collector:
  total_frames: 20000
