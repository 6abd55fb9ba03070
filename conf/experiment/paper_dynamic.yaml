# @package _global_
# Table 5 / Fig. 10: R-SAC on the paper's 7 targets, moving obstacles, 5 seeds.
# Run: rsac-train -m +experiment=paper_dynamic hydra/launcher=joblib hydra.launcher.n_jobs=2
#      (35 jobs, ~3.5 min each -> ~60 min with two in parallel)
experiment: paper_dynamic   # tag: rsac-report groups runs by (experiment, arm)
arm: ${algo.name}   # one arm (rsac); the swept env.target is a table row
defaults:
  - /grid/base_12k   # collector.total_frames 12000, eval.pretrained true (ablation_dynamic's Full arm is this run)
  - override /env: dynamic
eval:
  episodes: 100           # dynamic fields: 100 seeded episodes per target
hydra:
  sweep:
    dir: multirun/paper_dynamic/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      env.target: "[500,500],[600,600],[400,400],[600,100],[200,400],[300,500],[600,300]"
      seed: 0,1,2,3,4
