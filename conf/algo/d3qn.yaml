# @package _global_
# D3QN baseline: dueling double DQN (van Hasselt et al. 2016, Wang et al. 2016). DQN's config
# (conf/algo/dqn.yaml: discrete env, plain MLP trunk) with the double-DQN target and a dueling head.
defaults:
  - dqn
  - _self_
algo:
  name: d3qn
  double: true
  dueling: true
