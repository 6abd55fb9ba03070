# Plain MLP of the same width and depth as the residual-like network.
defaults:
  - residual
  - _self_
residual: false
