# How model=mlp1|mlp2|mlp3 are built and trained so that they learn: the
# study's depths with formula 16's taper (n/2 : n/8 : n/48) at width 256 (formula 16's 1638 was
# no better on the diagnosis validation seeds, 89.7 % both, and 7x slower: docs/models.md),
# inputs standardised with training-set statistics inside the network (so the logged model
# carries them), dropout 0.2 after each hidden layer, AdamW (decoupled weight decay 0.1).
# Use with trainer=diagnosis (early stopping on validation); experiment=diagnosis sets both.
# cost_weight > 0 makes the loss cost-sensitive (an Underest. costs more than an Overest., with
# the scoring's costs; models.CostSensitiveLoss); 0 is plain cross-entropy.
name: learning
hidden: {mlp1: [256], mlp2: [256, 64], mlp3: [256, 64, 11]}
dropout: 0.2
standardise: true
optimiser: {target: torch.optim.AdamW, lr: 0.001, weight_decay: 0.1}
cost_weight: 0.0
# > 0 adds a second output that localises the degraded dampers (one sigmoid per damper, binary
# cross-entropy with this weight; models.TorchClassifier); 0: the five categories only.
localisation_weight: 0.0
