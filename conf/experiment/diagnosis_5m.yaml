# @package _global_
# The diagnosis protocol on the study's own excitation (5-1000 m wavelengths):
# everything as experiment=diagnosis, other campaigns.
#   damperml-simulate experiment=diagnosis_5m
#   damperml-simulate experiment=diagnosis_5m simulate=diagnosis_test simulate.campaign=diagnosis-5m-test
#   damperml-features experiment=diagnosis_5m
#   damperml-train -m experiment=diagnosis_5m model=mlp1,mlp2,mlp3
defaults:
  - diagnosis
  - _self_

simulate:
  campaign: diagnosis-5m
  irregularity: {wavelength_min_m: 5.0}

features:
  campaign: [diagnosis-5m, diagnosis-5m-test]
  version: diagnosis-5m-transmissibility-v2   # v1: seeds 0-11

tracking:
  experiment_name: damperml-diagnosis-5m
