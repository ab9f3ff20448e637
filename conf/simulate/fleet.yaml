# The fleet campaign: the diagnosis protocol's conditions (1 m excitation,
# speeds drawn from 80-160 km/h, payload 0-4000 kg, sensor noise 0.05 m/s^2) for every scenario
# of scenarios=fleet (44: each primary vertical damper alone at 75/50/10 % c_nom, both dampers
# of each wheelset, multi-damper cases, Sc1-Sc8 among them), so a model sees the fault at every
# corner. One drawn speed per seed; seeds 0-15 (train 0-11, validate 12-15: conf/experiment/
# diagnosis_fleet.yaml; 704 runs, about 10 min on 2 cores; add seeds for a bigger study, the
# existing runs are kept); the test campaign is simulate=fleet_test. Select the scenarios with
# `scenarios=fleet` on the command line (experiment=diagnosis_fleet does).
defaults:
  - diagnosis
  - _self_
campaign: fleet
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
speed_sampling: {range_kmh: [80.0, 160.0], per_seed: 1}
