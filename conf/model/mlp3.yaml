# The study's 3-hidden-layer network (formula 16): 3276 -> 1638 -> 410 -> 68 -> 5.
defaults:
  - mlp1
  - _self_
name: mlp3
net:
  hidden: [1638, 410, 68]
