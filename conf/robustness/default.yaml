# damperml-robustness (src/damperml/apps/robustness.py): how far a trained
# diagnosis model carries when one condition of its held-out test campaign changes at a time.
# Every variant is the test campaign `base` plus its own overrides, simulated into its own
# campaign (named by a hash of its overrides, so identical variants share their runs and a
# rerun skips what exists), then scored by the model (damperml-evaluate on the campaign) and,
# with `detector`, by the Kalman-filter bank (damperml-detect) on the same runs.
#   damperml-robustness
#   damperml-robustness robustness.model_uri=models:/damperml-diagnosis@challenger
#   damperml-robustness robustness.select=[speed_kmh] robustness.detector=false
model_uri: models:/damperml-diagnosis@champion
experiment: diagnosis        # the protocol the model was trained with (conf/experiment/)
detector: true               # also score the Kalman-filter bank (coach_observer) on each variant
detector_sections: [5]       # the bank's sections (section 5, as damperml-detect; 0.8 s a run each)
output_dir: ${paths.figures_dir}/robustness
select: null                 # null: every axis below; or a list of axis names, e.g. [speed_kmh, coach]
# The reference condition: the diagnosis test campaign's settings (1 m excitation, sensor noise
# 0.05 m/s^2, payload U[0, 4000] kg, the nominal coach) on a held-out seed at one speed: 8 runs
# a variant (add seeds for tighter figures: simulate.seeds=[100,101,...] in `base`).
base:
  - simulate=diagnosis_test
  - simulate.seeds=[100]
  - simulate.speeds_kmh=[120.0]
# axis -> variants; `value` labels the x axis, `overrides` are added to `base`. The variant
# equal to the reference has no overrides (it is simulated once, shared by every axis).
axes:
  speed_kmh:
    - {value: 80, overrides: ["simulate.speeds_kmh=[80.0]"]}
    - {value: 100, overrides: ["simulate.speeds_kmh=[100.0]"]}
    - {value: 120, overrides: []}
    - {value: 140, overrides: ["simulate.speeds_kmh=[140.0]"]}
    - {value: 160, overrides: ["simulate.speeds_kmh=[160.0]"]}
  payload_kg:
    - {value: 0, overrides: [simulate.payload_variation=null, simulate.payload_kg=0.0]}
    - {value: 2000, overrides: [simulate.payload_variation=null, simulate.payload_kg=2000.0]}
    - {value: 4000, overrides: [simulate.payload_variation=null, simulate.payload_kg=4000.0]}
  sensor_noise_ms2:
    - {value: 0.0, overrides: [simulate.sensor_noise=null]}
    - {value: 0.05, overrides: []}
    - {value: 0.2, overrides: [simulate.sensor_noise.std_ms2=0.2]}
  wavelength_min_m:
    - {value: 5.0, overrides: [simulate.irregularity.wavelength_min_m=5.0]}
    - {value: 2.0, overrides: [simulate.irregularity.wavelength_min_m=2.0]}
    - {value: 1.0, overrides: []}
    - {value: 0.5, overrides: [simulate.irregularity.wavelength_min_m=0.5]}
  spectrum:
    - {value: german_high, overrides: []}
    - {value: german_low, overrides: [irregularity=german_low]}
  # A fleet's coaches differ from the training coach: A and B change the
  # primary vertical stiffness, the secondary vertical damping and the carbody mass by +-10 %
  # against conf/vehicle/manchester_coach.yaml (1220 kN/m, 20 kNs/m, 32000 kg).
  coach:
    - {value: nominal, overrides: []}
    - {value: A, overrides: [vehicle.primary.k_vertical_N_m=1342.0e3,
                             vehicle.secondary.c_vertical_Ns_m=18.0e3, vehicle.mass.carbody_kg=35200.0]}
    - {value: B, overrides: [vehicle.primary.k_vertical_N_m=1098.0e3,
                             vehicle.secondary.c_vertical_Ns_m=22.0e3, vehicle.mass.carbody_kg=28800.0]}
  # The wheel-rail contact: the models were trained on the linear contact; the real
  # S1002/UIC60 profiles with Hertz patches and FASTSIM are the rails a fleet runs on (at the
  # reference 120 km/h, below the profile coach's nonlinear critical speed of 144.5 km/h).
  contact:
    - {value: linear, overrides: []}
    - {value: profile, overrides: [vehicle=manchester_coach_profile]}
