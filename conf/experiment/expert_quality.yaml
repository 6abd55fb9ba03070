# @package _global_
# Issue 15: expert quality as an axis. R-SAC pre-trained on the demonstrations of four experts (expert.kind), then
# RL: does the policy after RL end shorter than its expert, and by how much? Static field, target (500, 500), 5 seeds.
# Expert ratios at (500, 500) (python benchmarks/expert_quality.py --episodes 0): exact 1.006, headings 1.058,
# bug 1.067, noisy 1.147 (kind_noise 0.5); over 200 random pairs: 1.005, 1.058, 1.138, 1.149.
# Per run: eval.json is the policy after RL, eval_pretrained.json the same evaluation of the policy after
# pre-training (checkpoints/pretrained.pt); the expert alone: rsac-eval policy=expert expert.kind=<kind>.
# Run: rsac-train -m +experiment=expert_quality   (20 jobs, about 3 min each here -> ~1 h)
experiment: expert_quality   # tag: rsac-report groups runs by (experiment, arm)
defaults:
  - /grid/base_12k   # collector.total_frames 12000, eval.pretrained true (the expert / pre-trained / after-RL table)
arm: expert=${expert.kind}   # the sweep's axis: expert=exact | expert=noisy | expert=headings | expert=bug
env:
  target: [500, 500]         # the paper map's grid target (the default, stated: the expert ratios above are for it)
hydra:
  sweep:
    dir: multirun/expert_quality/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      expert.kind: exact,noisy,headings,bug
      seed: 0,1,2,3,4
