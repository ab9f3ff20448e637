# More varied data for the extended protocol: several irregularity seeds, speeds
# drawn from 80-160 km/h, sensor noise and payload variation. Seeds >= 100 are held out for test
# by conf/split/extended.yaml and never used in training.
defaults:
  - study
  - _self_
campaign: extended
speeds_kmh: null
speed_sampling: {range_kmh: [80.0, 160.0], per_seed: 2}
# Seeds 0-20 for train/val (D2: 6-10 added because seeds 0-5 drew only one speed above
# 125 km/h, 154.4, while the held-out seeds 100/101 drew 153.5 and 156.7; 6-10 add 125.4,
# 128.7, 134.5, 140.4, 144.4, 147.1 km/h). Speeds per seed come from an own random stream, so
# adding seeds leaves the runs of the existing ones unchanged.
# Seeds 11-20 added next (D2) for more training data: with 0-10 the log-band logistic regression
# fits 78 % of the training windows but 43 % of validation (docs/results.md).
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 100, 101]
sensor_noise: {std_ms2: 0.05}
payload_variation: {max_kg: 4000.0}     # up to ~50 passengers
# Excitation down to 1 m wavelength: with the study's 5 m the rails excite the coach
# only up to V / 5 m = 4.4-8.9 Hz over 80-160 km/h, below the bogie modes (7-12 Hz) where the
# primary dampers act; 1 m reaches 22-44 Hz. The German spectrum carried down to 1 m, 261
# harmonics (docs/track.md: the choice, and statistics per wavelength band).
irregularity: {wavelength_min_m: 1.0}
contact_outputs: false     # accelerations only: 15 instead of 46 MB a run (campaigns of 1000s of runs)
# The campaigns built on these settings (extended, diagnosis, diagnosis-test, diagnosis-profile,
# fleet, ...: 60+ GB of runs behind docs/results.md) were simulated with etd2 at 8 substeps;
# pinned so that their runs keep their input hashes. A new campaign gains from the study's
# scheme (simulate.integrator=etd3_pec simulate.substeps=5): 0.4x the contact evaluations, and
# with 1 m waves too a smaller error than etd2 at 8 (docs/vehicle.md, "Integrator").
substeps: 8
integrator: etd2
