# @package _global_
# The extended protocol with the band features and the log-level logistic regression, the
# best model on validation in docs/results.md: `damperml-train experiment=extended_band`
# (after `damperml-features experiment=extended_band`).
defaults:
  - extended
  - override /features: extended_band
  - override /model: logreg_log

model:
  input_shape: [10, 36]
