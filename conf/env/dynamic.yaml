# The paper's field with moving obstacles (Section 4.3): every obstacle moves each step.
defaults:
  - static
  - _self_
dynamic: true
