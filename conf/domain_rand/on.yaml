# @package _global_
# Domain randomisation for training (issue 29): each episode draws each level uniformly in [0, level]
# (rsac_rl/envs/noise.py); the robustness benchmark sweeps each axis up to about these levels.
env:
  noise:
    lidar_std: 5.0
    lidar_dropout: 0.25
    pose_std: 5.0
    heading_std: 0.1
    action_std: 0.2
    latency_steps: 2
    randomize: true
eval:
  env:
    noise:                # the final evaluation without noise (benchmarks/robustness.py adds it per axis)
      lidar_std: 0.0
      lidar_dropout: 0.0
      pose_std: 0.0
      heading_std: 0.0
      action_std: 0.0
      latency_steps: 0
      randomize: false
