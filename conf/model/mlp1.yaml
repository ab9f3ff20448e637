# The study's 1-hidden-layer network (section 7.1, formula 16): inputs -> hidden ReLU -> 5
# softmax, cross-entropy. Widths, dropout, input standardisation and optimiser come from the
# `recipe` group: recipe=study (the root default and experiment=paper: 3276 -> 1638 -> 5, plain
# SGD lr 0.01 on the [0, 1] PSDs, Glorot-uniform weights as Keras) or recipe=learning
# (experiment=diagnosis: width 256, standardised inputs, dropout 0.2, AdamW).
_target_: damperml.ml.models.TorchClassifier
name: mlp1
# > 0: a second output, one sigmoid per damper, that localises the degraded dampers
localisation_weight: ${recipe.localisation_weight}
net:
  _target_: damperml.ml.models.MLP
  _partial_: true          # built for the data's bins x columns (TorchClassifier)
  hidden: ${recipe.hidden.mlp1}
  activation: ReLU
  dropout: ${recipe.dropout}
  init: glorot_uniform
  standardise: ${recipe.standardise}   # training-set statistics, fitted inside the model
optimiser:
  _target_: ${recipe.optimiser.target}
  _partial_: true
  lr: ${recipe.optimiser.lr}
  weight_decay: ${recipe.optimiser.weight_decay}
loss:
  _target_: damperml.ml.models.CostSensitiveLoss
  # > 0 adds cost_weight x the expected cost of the predicted category, with the scoring's
  # costs (an Underest. costs more than an Overest.); 0 is plain cross-entropy
  cost_weight: ${recipe.cost_weight}
  underest: ${scoring.cost.underest}
  overest: ${scoring.cost.overest}
  scale_with_distance: ${scoring.cost.scale_with_distance}
