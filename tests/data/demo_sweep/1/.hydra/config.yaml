env:
  layout: paper
  start:
  - 0
  - 0
  target:
  - 500
  - 500
  dynamic: false
  obstacle_speed: 2.0
  max_steps: 1000
  step_length: 5.0
  goal_radius: 5.0
  robot_radius: 0.0
  action: continuous
  num_headings: 8
  lidar_rays: 16
  lidar_range: 100.0
  min_target_distance: 50.0
  edge_target_prob: 0.0
  layout_seeds:
  - 0
  - 10000
  random_layout:
    num_obstacles: 8
    min_size: 30.0
    max_size: 120.0
  reward:
    progress: 1.0
    closer: 0.0
    farther: -0.1
    step: 0.0
    collision: -10.0
    out_of_field: -1.0
    goal: 10.0
  compile: false
model:
  residual: true
  hidden: 64
  depth: 3
algo:
  name: rsac
  n_step: 5
  gamma: 0.99
  batch_size: 64
  buffer_size: 100000
  lr: 0.0005
  prioritized: true
  per_alpha: 0.6
  per_beta: 0.4
  expert_pretrain: true
  pretrain_steps: 1500
  expert_ratio: 0.5
  utd_ratio: 0.25
  target_update: 0.005
  grad_clip: 10.0
  fused: false
  compile: false
  prefetch: null
  pretrain_batch_size: null
  pretrain_lr: null
  pretrain_cosine: false
  bc_weight: 0.4
  alpha_init: 0.05
  target_entropy: auto
  target_entropy_weight: 0.6
collector:
  num_envs: 8
  frames_per_batch: 64
  total_frames: 1024
  init_random_frames: 0
expert:
  clearance: 5.0
  noise: 0.3
  num_envs: 64
  frames: 16384
  random_starts: true
  dataset: null
  dagger_rounds: 0
  dagger_steps: null
eval:
  episodes: 1
  targets:
  - - 500
    - 500
  - - 400
    - 400
  - - 200
    - 400
  start: null
  random_episodes: null
  deterministic: true
  max_steps: 400
  plots: true
  use_best: false
  env: {}
logger:
  backend: csv
  log_interval: 1
policy: null
checkpoint: null
seed: 1
device: cpu
threads: 1
resume: true
checkpoint_interval: 5
experiment: ablation
arm: full
