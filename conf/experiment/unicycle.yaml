# @package _global_
# Issue 29: R-SAC for a differential-drive robot (env.robot.kinematics=unicycle: forward speed in [0, 5] per
# step, turn rate up to pi/4 per step, heading in the state, egocentric lidar) on the paper's 7 targets, static
# obstacles, 5 seeds; the expert is the pure-pursuit tracker of the planner's path (rsac_rl/planning/steering_expert.py).
# Run: rsac-train -m +experiment=unicycle hydra/launcher=joblib hydra.launcher.n_jobs=2
# Scored among moving obstacles with the shield too: python benchmarks/steering_grid.py multirun/unicycle/<stamp>
experiment: unicycle   # tag: rsac-report groups runs by (experiment, arm)
arm: ${env.robot.kinematics}
defaults:
  - /grid/base_12k
  - override /env: static
env:
  robot:
    kinematics: unicycle
    start_heading: target   # each episode starts facing the target (as the car: a mission starts oriented)
eval:
  episodes: 1             # one start pose per target (the paper's)
hydra:
  sweep:
    dir: multirun/unicycle/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      env.target: "[500,500],[600,600],[400,400],[600,100],[200,400],[300,500],[600,300]"
      seed: 0,1,2,3,4
