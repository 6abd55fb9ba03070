# rsac_rl main config: `rsac-train` composes this with the groups below; any key can be overridden,
# e.g. `rsac-train env=dynamic algo.n_step=10 seed=3`, and swept with `-m`.
defaults:
  - base_config          # the typed schema (rsac_rl/configs.py): unknown keys and wrong types fail at once
  - env: static          # static | dynamic
  - model: residual      # residual | mlp (model.residual=false)
  - algo: rsac           # rsac (residual + expert + n-step + PER) | sac (plain SAC, selects model=mlp) | dqn | d3qn (baselines: select env.action=discrete + model=mlp)
  - _self_

policy: null             # rsac-eval: expert (the exact-planner expert) | random (uniform random actions) ...
checkpoint: null         # ... or the path of a checkpoint (checkpoints/last.pt or best.pt of a run)
seed: 0                  # seeds torch, the env generators and the collector
device: cpu              # torch device for networks and env
threads: 1               # torch CPU threads; 1 is fastest on a 2-core machine (2 threads make OpenMP spin)
experiment: null         # tag of the experiment grid (conf/experiment/*.yaml set it); rsac-report groups by it
arm: null                # tag of the arm within the grid (conf/arm/*.yaml or the grid's sweep axis)

collector:
  num_envs: 16           # robots stepped together while training (the env's num_envs for training)
  frames_per_batch: 256  # robot-steps per collector batch (over all robots)
  total_frames: 10000    # RL frames after pre-training; 0 = pre-training only (make train: ~2 min here)
  init_random_frames: 0  # random-action frames before the policy acts (0: expert pre-training warms up)

expert:
  kind: exact            # exact (the planner) | noisy (heading error in the labels too) | headings | bug (reactive)
  kind_noise: 0.5        # kind=noisy: std (radians) of the teacher's heading error, executed and labelled (~1.15x)
  headings: 8            # kind=headings: the planner's action snapped to this many headings, full steps (~1.06x)
  clearance: 5.0         # the demonstrations keep this distance from obstacles (optimal paths touch corners)
  noise: 0.3             # DART: std of the heading noise (radians) injected while the expert labels clean actions
  num_envs: 256          # robots rolled out at once to collect the demonstrations (was expert.episodes)
  frames: 60000          # demonstration transitions to collect
  random_starts: true    # demonstrations also start from random points (recovering from drift)
  dataset: null          # path of a saved dataset (rsac-expert) to load instead of collecting
  dagger_rounds: 0       # DAgger rounds after BC: the pre-trained actor drives, the expert labels its states, BC again
  dagger_steps: null     # BC steps after each DAgger round (null = algo.pretrain_steps)
  label: waypoint        # waypoint: a label steps to the next path vertex | along_path: a full step along the path (polygon fields)
  fallback_clearances: []  # clearances tried between expert.clearance and 0 where a path has no room for it (metres)
  slot_lifetime: 0       # generated fields: steps before a demo / DAgger field is replaced (0: env.random_layout's)

eval:
  episodes: 1            # episodes per target (one batched rollout); >1 matters for dynamic fields
  targets: null          # list of [x, y] and/or "random" (random start/target pairs); null = the env's target
  start: null            # start of the fixed-target episodes; null = env.start
  random_episodes: null  # episodes of a "random" target row; null = eval.episodes
  deterministic: true    # evaluate the policy's mode (mean action)
  max_steps: null        # null = env.max_steps
  plots: true            # write plots/path_*.png
  use_best: false        # rsac-train: evaluate checkpoints/best.pt (best quick eval) instead of the final policy
  shield: false          # the policy wears the safety shield (rsac_rl/safety): unsafe moves replaced before a step
  recovery: false        # a robot without progress for 40 steps acts on sampled actions for 20 (rsac_rl/safety/recovery.py)
  recovery_by: sample    # sample | expert: the exact planner drives a stuck robot to the end of its episode
  pretrained: false      # rsac-train: also evaluate checkpoints/pretrained.pt (the policy before RL) -> eval_pretrained.json
  env: {}                # env overrides for the final evaluation only, e.g. held-out fields:
                         # +eval.env.layout_seeds=[100000,110000] (+eval.env.layout=paper, +eval.env.dynamic=true)

logger:
  backend: csv           # csv | tensorboard | wandb | mlflow
  log_interval: 1        # log train/* every this many collector batches

resume: true             # re-running a command in the same run dir continues from checkpoints/state.pt (a run
                         # that finished with the same config and code is returned as it is); false: start over
reuse_runs: null         # a directory: a run whose config (tags aside) and code equal a finished run's below it
                         # copies that run's outputs instead of training (rsac_rl/training/reuse.py; make paper)
checkpoint_interval: 5   # rsac-train: save checkpoints/last.pt (and best.pt) every this many collector batches
