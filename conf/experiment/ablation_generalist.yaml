# @package _global_
# Issue 15: the ablation in the generalist regime, where one policy must reach any target from any start
# (random start/target pairs on the paper map, 15 % of targets on the field's edge) and a lighter pre-training
# than +experiment=generalist's (200k expert frames, no DAgger rounds, 3k BC steps of batch 512 instead of
# 600k frames and 30k steps) leaves RL more to do. 12k RL frames with the expert labelling the collected states
# (algo.bc_online, as the generalist). Arms (conf/arm/): Full (n = 5), w/o residual-like network, w/o
# multi-step TD (n = 1), n = 10; 5 seeds. eval_pretrained.json: the same evaluation before RL.
# With reuse_runs (make paper sets it) the n = 1 and n = 10 arms start from the Full arm's pre-training of the
# same seed (rsac_rl/training/shared_pretraining.py): 10 pre-trainings for 20 runs.
# Run: rsac-train -m +experiment=ablation_generalist hydra/launcher=joblib hydra.launcher.n_jobs=2
#      reuse_runs=multirun/ablation_generalist   (20 jobs)
experiment: ablation_generalist   # tag: rsac-report groups runs by (experiment, arm)
defaults:
  - /targets/paper7_random   # eval: the 7 paper targets from (0, 0) and 500 random pairs
  - /grid/base_12k   # collector.total_frames 12000, eval.pretrained true
env:
  start: random
  target: random
  edge_target_prob: 0.15
expert:
  frames: 200000
  num_envs: 512
algo:
  pretrain_steps: 3000
  pretrain_batch_size: 512
  pretrain_cosine: true
  pretrain_lr: 1.0e-3
  buffer_size: 200000
  bc_online: true
hydra:
  sweep:
    dir: multirun/ablation_generalist/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      +arm: full,no_residual,no_multistep,n_step_10
      seed: 0,1,2,3,4
