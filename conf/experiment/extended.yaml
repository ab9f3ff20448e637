# @package _global_
# Extended protocol: the varied data of the features stage (seeds, speeds, windows, noise),
# a held-out split, model selection on validation (early stopping on the validation loss,
# best epoch restored; scikit-learn baselines pick their hyper-parameters on validation).
# Any model: `damperml-train experiment=extended model=cnn1d`.
defaults:
  - override /simulate: extended
  - override /features: extended
  - override /split: extended
  - override /model: mlp1_std
  - override /trainer: extended

tracking:
  experiment_name: damperml-extended
