# @package _global_
# A small diagnosis campaign for `make demo`: the diagnosis protocol
# (experiment=diagnosis: 1 m excitation, noise, payload, transmissibility, recipe=learning) on
# the first 4 km of the track, one drawn speed per seed; train seeds 0-2, validate 3-4, test on
# the held-out campaign demo-diagnosis-test (seeds 100-101 at 120 km/h). Small and quick, not a
# result: the figures of docs/results.md come from experiment=diagnosis.
defaults:
  - diagnosis
  - _self_

simulate:
  campaign: demo-diagnosis
  seeds: [0, 1, 2, 3, 4]
  speed_sampling: {range_kmh: [80.0, 160.0], per_seed: 1}
  s_end_m: 4000.0

features:
  campaign: [demo-diagnosis, demo-diagnosis-test]
  version: demo-diagnosis-transmissibility-v1

split:
  train: {seeds: [0, 1, 2]}
  val: {seeds: [3, 4]}
  test: {seeds: [100, 101]}

tracking:
  experiment_name: damperml-diagnosis-demo
