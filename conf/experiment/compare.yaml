# @package _global_
# Tables 4 and 6 / Figs. 9 and 12: DQN vs D3QN vs R-SAC at (500, 500), static and dynamic, 5 seeds.
# Run: rsac-train -m +experiment=compare hydra/launcher=joblib hydra.launcher.n_jobs=2
#      (30 jobs: DQN / D3QN ~1 min, R-SAC ~3.5 min each -> 26 min measured with two in parallel)
experiment: compare   # tag: rsac-report groups runs by (experiment, arm)
defaults:
  - /grid/base_12k   # collector.total_frames 12000, eval.pretrained true
arm: ${algo.name}   # the sweep's algorithm axis: dqn | d3qn | rsac (env static/dynamic is the report's section)
hydra:
  sweep:
    dir: multirun/compare/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      algo: dqn,d3qn,rsac
      env: static,dynamic
      seed: 0,1,2,3,4
