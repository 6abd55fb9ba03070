# @package _global_
# Figs. 13-14: R-SAC with n-step 1, 5, 10, static field, target (500, 500), 5 seeds.
# Run: rsac-train -m +experiment=nstep   (15 jobs, about 3 min each here -> ~25 min with two in parallel; make sweep)
experiment: nstep   # tag: rsac-report groups runs by (experiment, arm)
defaults:
  - /grid/base_12k   # collector.total_frames 12000, eval.pretrained true
arm: n_step=${algo.n_step}   # the sweep's n-step axis: n_step=1 | n_step=5 | n_step=10
hydra:
  sweep:
    dir: multirun/nstep/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      algo.n_step: 1,5,10
      seed: 0,1,2,3,4
