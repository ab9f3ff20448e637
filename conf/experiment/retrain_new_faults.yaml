# @package _global_
# Retraining on new simulated data (README "Retraining on new simulated data"): the
# diagnosis protocol (experiment=diagnosis: 1 m excitation, noise, payload, transmissibility
# features, recipe=learning) on a NEW campaign: irregularity seeds 200-205 that no earlier
# campaign used, fixed speeds 90 and 140 km/h (the diagnosis campaigns drew 80-160 km/h or ran
# 100 and 150), and the scenario set conf/scenarios/new_faults.yaml (Sc1-Sc8 plus Sc9, Sc10,
# faults Tab. 5 does not have). The dataset holds the diagnosis campaign and the new one; the
# challenger trains on both (new seeds 200-202) and validates on seeds 9-11 and 203; seeds 204
# and 205 of the new campaign are its held-out test, on which the champion and the challenger
# are scored side by side (damperml-evaluate evaluate.subset=test).
#   damperml-simulate experiment=retrain_new_faults
#   damperml-features experiment=retrain_new_faults
#   damperml-train -m experiment=retrain_new_faults model=mlp1,mlp2,mlp3
defaults:
  - diagnosis
  - override /scenarios: new_faults
  - _self_

simulate:
  campaign: retrain-new-faults
  seeds: [200, 201, 202, 203, 204, 205]
  speed_sampling: null
  speeds_kmh: [90.0, 140.0]

features:
  campaign: [diagnosis, retrain-new-faults]
  version: retrain-new-faults-transmissibility-v1

split:
  train: {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 200, 201, 202]}
  val: {seeds: [9, 10, 11, 203]}
  test: {seeds: [204, 205]}

tracking:
  experiment_name: damperml-retrain-new-faults
