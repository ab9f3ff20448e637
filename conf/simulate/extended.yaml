# More varied data for the extended protocol (issue 4/5): several irregularity seeds, speeds
# drawn from 80-160 km/h, sensor noise and payload variation. Seeds >= 100 are held out for test
# by conf/split/extended.yaml and never used in training.
defaults:
  - study
  - _self_
campaign: extended
speeds_kmh: null
speed_sampling: {range_kmh: [80.0, 160.0], per_seed: 2}
seeds: [0, 1, 2, 3, 4, 5, 100, 101]
sensor_noise: {std_ms2: 0.05}
payload_variation: {max_kg: 4000.0}     # up to ~50 passengers
