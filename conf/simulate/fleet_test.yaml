# The fleet campaign's held-out test data: the settings of simulate=fleet on
# irregularity seed 100, which no training or validation run uses, at 120 km/h (44 runs).
defaults:
  - fleet
  - _self_
campaign: fleet-test
seeds: [100]
speed_sampling: null
speeds_kmh: [120.0]
