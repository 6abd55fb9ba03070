# @package _global_
# Issue 15: the ablation among moving obstacles, where collisions and detours give the mechanisms room.
# Full / w/o residual-like network / w/o multi-step TD (n = 1) / n = 10 (conf/arm/), target (500, 500),
# 12k RL frames, 100 seeded episodes per run, 5 seeds. (w/o expert experience is left out: it does not reach
# the target in 12k frames even in the static field, Table 7.)
# Run: rsac-train -m +experiment=ablation_dynamic hydra/launcher=joblib hydra.launcher.n_jobs=2
#      (20 jobs, about 3 min each here -> ~35 min with two in parallel)
experiment: ablation_dynamic   # tag: rsac-report groups runs by (experiment, arm)
defaults:
  - /grid/base_12k   # collector.total_frames 12000, eval.pretrained true
  - override /env: dynamic
env:
  target: [500, 500]
eval:
  episodes: 100
hydra:
  sweep:
    dir: multirun/ablation_dynamic/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      +arm: full,no_residual,no_multistep,n_step_10
      seed: 0,1,2,3,4
