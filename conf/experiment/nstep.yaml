# @package _global_
# Figs. 13-14: R-SAC with n-step 1, 5, 10, static field, target (500, 500), 3 seeds.
# Run: rsac-train -m +experiment=nstep   (9 jobs, about 3 min each here -> ~27 min; make sweep)
experiment: nstep
collector:
  total_frames: 12000
hydra:
  sweep:
    dir: multirun/nstep/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      algo.n_step: 1,5,10
      seed: 0,1,2
