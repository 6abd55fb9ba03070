# @package _global_
# Issue 29: R-SAC for a car-like robot (env.robot.kinematics=ackermann: speed in [-2.5, 5] per step (reverse
# at half speed), turning radius >= 20, steering <= 0.6 rad, egocentric lidar) on the paper's 7 targets, static
# obstacles, 5 seeds; the expert is the pure-pursuit tracker of the planner's path (rsac_rl/planning/steering_expert.py).
# Run: rsac-train -m +experiment=ackermann hydra/launcher=joblib hydra.launcher.n_jobs=2
# Scored among moving obstacles with the shield too: python benchmarks/steering_grid.py multirun/ackermann/<stamp>
experiment: ackermann   # tag: rsac-report groups runs by (experiment, arm)
arm: ${env.robot.kinematics}
defaults:
  - /grid/base_12k
  - override /env: static
env:
  robot:
    kinematics: ackermann
    v_min: -2.5
    min_turn_radius: 20.0
    start_heading: target   # facing the target: in the (0, 0) corner a car facing out cannot move at all
eval:
  episodes: 1             # one start pose per target (the paper's)
hydra:
  sweep:
    dir: multirun/ackermann/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      env.target: "[500,500],[600,600],[400,400],[600,100],[200,400],[300,500],[600,300]"
      seed: 0,1,2,3,4
