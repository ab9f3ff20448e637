# @package _global_
# The diagnosis protocol on the fleet scenarios: the 44 scenarios of
# scenarios=fleet (every damper alone at 75/50/10 % c_nom, both of each wheelset, multi-damper
# cases), transmissibility features, the study's depths with recipe=learning, and a second
# output that localises the degraded dampers (recipe.localisation_weight > 0: one sigmoid per
# damper beside the five categories). Train seeds 0-11, validate 12-15; test on simulate=fleet_test
# (seed 100 at 120 km/h), which no choice sees. The Sc1-Sc8 table and the fleet table are
# both in the report (the fleet's scenarios are scored by name).
#   damperml-simulate experiment=diagnosis_fleet
#   damperml-simulate experiment=diagnosis_fleet simulate=fleet_test
#   damperml-features experiment=diagnosis_fleet
#   damperml-train -m experiment=diagnosis_fleet model=mlp1,mlp2,mlp3
defaults:
  - diagnosis
  - override /scenarios: fleet
  - override /simulate: fleet
  - _self_

features:
  campaign: [fleet, fleet-test]
  version: fleet-transmissibility-v3

split:
  train: {seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]}
  val: {seeds: [12, 13, 14, 15]}
  test: {seeds: [100]}

recipe:
  localisation_weight: 1.0

tracking:
  experiment_name: damperml-diagnosis-fleet
