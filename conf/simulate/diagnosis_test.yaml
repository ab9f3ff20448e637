# The diagnosis protocol's held-out test data: the settings of simulate=diagnosis on
# irregularity seeds 100-103, which no training or validation run uses, at two fixed speeds
# inside the trained range (100 and 150 km/h). Its payload and noise draws are its own.
defaults:
  - diagnosis
  - _self_
campaign: diagnosis-test
seeds: [100, 101, 102, 103]
speed_sampling: null
speeds_kmh: [100.0, 150.0]
