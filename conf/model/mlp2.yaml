# The study's 2-hidden-layer network (formula 16): 3276 -> 1638 -> 410 -> 5.
defaults:
  - mlp1
  - _self_
name: mlp2
net:
  hidden: [1638, 410]
