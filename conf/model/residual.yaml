# Residual-like network (Section 3.1, Fig. 3): the raw input is concatenated into every hidden layer.
defaults:
  - /schema/model@_here_  # the typed schema (rsac_rl.configs.ModelConfig)
  - _self_
residual: true           # false = plain MLP of the same width and depth ("w/o residual-like network")
hidden: 256              # Table 1
depth: 3                 # hidden layers
target_bearing: false    # also feed the unit vector to the target (scale-free; the observation's vector is over the field's size)
