hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: /tmp/rsac_demo_gen/sweep3
    subdir: ${hydra.job.num}
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params:
      +arm: full,no_expert,no_residual,no_multistep
      seed: 0,1,2
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: MULTIRUN
  searchpath: []
  callbacks: {}
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra.sweep.dir=/tmp/rsac_demo_gen/sweep3
    - hydra.mode=MULTIRUN
    task:
    - +experiment=ablation
    - seed=0,1
    - collector.num_envs=8
    - collector.frames_per_batch=64
    - collector.total_frames=1024
    - algo.pretrain_steps=1500
    - algo.batch_size=64
    - algo.utd_ratio=0.25
    - expert.frames=16384
    - expert.num_envs=64
    - model.hidden=64
    - eval.max_steps=400
    - eval.targets=[[500,500],[400,400],[200,400]]
  job:
    name: common
    chdir: null
    override_dirname: +experiment=ablation,algo.batch_size=64,algo.pretrain_steps=1500,algo.utd_ratio=0.25,collector.frames_per_batch=64,collector.num_envs=8,collector.total_frames=1024,eval.max_steps=400,eval.targets=[[500,500],[400,400],[200,400]],expert.frames=16384,expert.num_envs=64,model.hidden=64,seed=0,1
    id: ???
    num: ???
    config_name: config
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /tmp/rsac_demo_gen
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/main/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: ???
    choices:
      experiment: ablation
      algo: rsac
      model: residual
      env: static
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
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
seed: 0
device: cpu
threads: 1
resume: true
checkpoint_interval: 5
experiment: ablation
arm: null
