# @package _global_
# Table 3 / Fig. 7: R-SAC on the paper's 7 targets, static obstacles, 5 seeds.
# Run: rsac-train -m +experiment=paper_static hydra/launcher=joblib hydra.launcher.n_jobs=2
#      (35 jobs, ~3.3 min each -> ~62 min with two in parallel; 74 min measured with ~12 min of pauses)
experiment: paper_static   # tag: rsac-report groups runs by (experiment, arm)
arm: ${algo.name}   # one arm (rsac); the swept env.target is a table row
defaults:
  - /grid/base_12k   # collector.total_frames 12000, eval.pretrained true (RL's change; expert_quality's exact arm is this run)
  - override /env: static
hydra:
  sweep:
    dir: multirun/paper_static/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      env.target: "[500,500],[600,600],[400,400],[600,100],[200,400],[300,500],[600,300]"
      seed: 0,1,2,3,4
