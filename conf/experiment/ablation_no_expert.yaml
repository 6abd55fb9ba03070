# @package _global_
# Issue 15: the ablation without expert experience, at a budget where R-SAC without demonstrations learns.
# Every arm has no pre-training, no demos in the replay stream and no BC term (conf/arm/no_expert.yaml's keys,
# set here for all arms) and starts from 2,048 random-action frames. Budget: 40k RL frames (10k updates):
# at 12k frames 2 of 5 no-expert runs arrive (Table 7); a 60k-frame pilot (seed 0) first arrived at 14k
# frames and arrived in ~75 % of its quick evaluations from 35k frames on. Arms (conf/arm/): Full (n = 5,
# residual-like), w/o residual-like network, w/o multi-step TD (n = 1). Static field, target (500, 500), 5 seeds.
# Run: rsac-train -m +experiment=ablation_no_expert hydra/launcher=joblib hydra.launcher.n_jobs=2
#      (15 jobs, ~7 min each here -> ~55 min with two in parallel)
experiment: ablation_no_expert   # tag: rsac-report groups runs by (experiment, arm)
env:
  target: [500, 500]
algo:
  expert_pretrain: false
  expert_ratio: 0.0
  bc_weight: 0.0
collector:
  total_frames: 40000
  init_random_frames: 2048
hydra:
  sweep:
    dir: multirun/ablation_no_expert/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      +arm: full,no_residual,no_multistep
      seed: 0,1,2,3,4
