# @package _global_
# Table 7 / Figs. 15-16: Full vs w/o expert experience vs w/o residual-like network vs w/o multi-step TD,
# static field, target (500, 500), 5 seeds. Each arm differs from Full by config keys only (conf/arm/).
# Run: rsac-train -m +experiment=ablation   (20 jobs, about 3 min each here -> ~30 min with two in parallel; make ablation)
experiment: ablation   # tag: rsac-report groups runs by (experiment, arm); the arm tag comes from conf/arm/ (+arm=...)
defaults:
  - /grid/base_12k   # collector.total_frames 12000, eval.pretrained true
hydra:
  sweep:
    dir: multirun/ablation/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      +arm: full,no_expert,no_residual,no_multistep
      seed: 0,1,2,3,4
