# @package _global_
# Table 3 / Fig. 7: R-SAC on the paper's 7 targets, static obstacles, 2 seeds.
# Run: rsac-train -m +experiment=paper_static   (14 jobs, about 3 min each here -> ~45 min)
experiment: paper_static   # tag: rsac-report groups runs by (experiment, arm)
arm: ${algo.name}   # one arm (rsac); the swept env.target is a table row
defaults:
  - override /env: static
collector:
  total_frames: 12000
hydra:
  sweep:
    dir: multirun/paper_static/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      env.target: "[500,500],[600,600],[400,400],[600,100],[200,400],[300,500],[600,300]"
      seed: 0,1
