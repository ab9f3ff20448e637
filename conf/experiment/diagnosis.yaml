# @package _global_
# The diagnosis protocol: excitation down to 1 m wavelength, speeds drawn from
# 80-160 km/h, payload 0-4000 kg, sensor noise 0.05 m/s^2 (simulate=diagnosis, seeds 0-99);
# transmissibility features (20 x 1 Hz bands x 42 columns) per 500 m window; train on seeds
# 0-53 and 60-99, validate on seeds 54-59 over every section; test on the held-out campaign
# simulate=diagnosis_test (seeds 100-103 at 100 and 150 km/h), which no choice sees. The
# study's depths trained so that they learn (recipe=learning, trainer=diagnosis).
#   damperml-simulate experiment=diagnosis
#   damperml-simulate experiment=diagnosis simulate=diagnosis_test
#   damperml-features experiment=diagnosis
#   damperml-train -m experiment=diagnosis model=mlp1,mlp2,mlp3
defaults:
  - override /simulate: diagnosis
  - override /features: transmissibility
  - override /split: diagnosis
  - override /model: mlp1
  - override /recipe: learning
  - override /trainer: diagnosis

features:
  campaign: [diagnosis, diagnosis-test]
  version: diagnosis-transmissibility-v2   # v1: seeds 0-11 (train 0-8, val 9-11); v2: 0-99

tracking:
  experiment_name: damperml-diagnosis
