# @package _global_
# Issue 15: the ablation's mechanisms where they can matter. Pre-training on the 8-heading expert
# (expert.kind=headings: optimality ratio 1.058 at (500, 500); the pre-trained policy 1.030) leaves RL a few
# per cent to gain, which the exact expert (1.006) does not. Arms (conf/arm/): Full (n = 5), w/o residual-like
# network, w/o multi-step TD (n = 1), n = 10. Static field, target (500, 500), 12k RL frames, 5 seeds.
# eval_pretrained.json of each run is the same evaluation before RL: RL's change per arm.
# Run: rsac-train -m +experiment=mechanisms_headings hydra/launcher=joblib hydra.launcher.n_jobs=2
#      (20 jobs, about 3 min each here -> ~35 min with two in parallel)
experiment: mechanisms_headings   # tag: rsac-report groups runs by (experiment, arm)
defaults:
  - /grid/base_12k   # collector.total_frames 12000, eval.pretrained true
expert:
  kind: headings
env:
  target: [500, 500]
hydra:
  sweep:
    dir: multirun/mechanisms_headings/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      +arm: full,no_residual,no_multistep,n_step_10
      seed: 0,1,2,3,4
