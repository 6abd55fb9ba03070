# @package _global_
# Issue 29's robustness table: R-SAC at (500, 500) from (0, 0) for the holonomic and the unicycle robot, trained
# without and with domain randomisation (+domain_rand=on: every noise axis randomised per episode), 5 seeds.
# Run: rsac-train -m +experiment=robust hydra/launcher=joblib hydra.launcher.n_jobs=2   (20 runs)
# Table: python benchmarks/robustness.py --group holonomic='multirun/robust/<stamp>/*holonomic*off*/checkpoints/last.pt' ...
experiment: robust
arm: ${env.robot.kinematics}
defaults:
  - /grid/base_12k
  - override /env: static
env:
  target: [500, 500]
  robot:
    start_heading: target   # each episode starts facing the target (a mission starts oriented)
eval:
  episodes: 20
hydra:
  sweep:
    dir: multirun/robust/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
  sweeper:
    params:
      env.robot.kinematics: holonomic,unicycle
      +domain_rand: off,on
      seed: 0,1,2,3,4
