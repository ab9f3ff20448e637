# The diagnosis protocol's training and validation data: the extended settings
# (speeds drawn from 80-160 km/h, payload 0-4000 kg, sensor noise 0.05 m/s^2, excitation down to
# 1 m wavelength) for 100 irregularity seeds. conf/split/diagnosis.yaml trains on seeds 0-53 and
# 60-99 and validates on seeds 54-59 over every section (seeds 12-99 added to the first 12
# because the validation windows still rose with every training seed added: docs/results.md
# 0.1). The test data is another campaign (simulate=diagnosis_test: seeds 100-103 at fixed
# speeds), never used for a choice; a seed is a track, so those seeds never appear here.
# The study's 5 m band: simulate.irregularity.wavelength_min_m=5.0 with another campaign name
# (experiment=diagnosis_5m does both).
defaults:
  - extended
  - _self_
campaign: diagnosis
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22,
        23, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43,
        44, 45, 46, 47, 48, 49, 50, 51, 52, 53, 54, 55, 56, 57, 58, 59, 60, 61, 62, 63, 64,
        65, 66, 67, 68, 69, 70, 71, 72, 73, 74, 75, 76, 77, 78, 79, 80, 81, 82, 83, 84, 85,
        86, 87, 88, 89, 90, 91, 92, 93, 94, 95, 96, 97, 98, 99]
speed_sampling: {range_kmh: [80.0, 160.0], per_seed: 2}
