# @package _global_
# The study's protocol (sections 7.1 and 8): train on sections 1-4, validate on 6, test on 5,
# both speeds combined, the study's networks (model=mlp1|mlp2|mlp3), SGD, 1000 epochs, no
# early stopping. `damperml-train -m experiment=paper model=mlp1,mlp2,mlp3` reproduces Tab. 7-9.
defaults:
  - override /simulate: study
  - override /features: study
  - override /split: study
  - override /model: mlp1
  - override /trainer: paper

tracking:
  experiment_name: damperml-paper
