# @package _global_
# The diagnosis protocol on the real-profile coach (the classifier
# results where the contact changes them): everything as experiment=diagnosis, with
# vehicle=manchester_coach_profile and other campaigns. Measured (docs/results.md 0.7) with 18
# and 36 training seeds, against models trained on the same seeds of the linear coach:
#   damperml-simulate experiment=diagnosis_profile 'simulate.seeds=[0,1,...,35,54,55,...,59]'
#   damperml-simulate experiment=diagnosis_profile simulate=diagnosis_test \
#       simulate.campaign=diagnosis-profile-test
#   damperml-features experiment=diagnosis_profile
#   damperml-train -m experiment=diagnosis_profile model=mlp1,mlp2,mlp3 \
#       recipe.cost_weight=0.0,1.0 'split.train.seeds=[0,1,...,35]'
defaults:
  - diagnosis
  - override /vehicle: manchester_coach_profile
  - _self_

simulate:
  campaign: diagnosis-profile

features:
  campaign: [diagnosis-profile, diagnosis-profile-test]
  version: diagnosis-profile-transmissibility-v2   # v1: seeds 0-17 and 54-59; v2: 0-35, 54-59

tracking:
  experiment_name: damperml-diagnosis-profile
