seed: 0
paths:
  root_dir: .
  data_dir: ./data
  raw_dir: ./data/raw
  features_dir: ./data/features
  figures_dir: ./figures
track:
  name: zmigrod
  length_m: 7725.0
  elements:
  - type: tangent
    start_m: 0.0
    end_m: 56.595
  - type: transition
    start_m: 56.595
    end_m: 186.595
  - type: curve
    start_m: 186.595
    end_m: 1754.47
    radius_m: 600.0
    cant_m: 0.15
    direction: left
  - type: transition
    start_m: 1754.47
    end_m: 1884.47
  - type: tangent
    start_m: 1884.47
    end_m: 1938.97
  - type: transition
    start_m: 1938.97
    end_m: 2018.97
  - type: curve
    start_m: 2018.97
    end_m: 2052.53
    radius_m: 800.0
    cant_m: 0.09
    direction: left
  - type: transition
    start_m: 2052.53
    end_m: 2132.53
  - type: tangent
    start_m: 2132.53
    end_m: 2159.93
  - type: transition
    start_m: 2159.93
    end_m: 2261.13
  - type: curve
    start_m: 2261.13
    end_m: 2410.02
    radius_m: 700.0
    cant_m: 0.115
    direction: right
  - type: transition
    start_m: 2410.02
    end_m: 2511.22
  - type: tangent
    start_m: 2511.22
    end_m: 3045.863
  - type: transition
    start_m: 3045.863
    end_m: 3165.863
  - type: curve
    start_m: 3165.863
    end_m: 6347.747
    radius_m: 900.0
    cant_m: 0.1
    direction: left
  - type: transition
    start_m: 6347.747
    end_m: 6467.747
  - type: tangent
    start_m: 6467.747
    end_m: 7725.0
  sections:
  - number: 1
    start_m: 0.0
    end_m: 1861.0
  - number: 2
    start_m: 1862.0
    end_m: 2141.0
  - number: 3
    start_m: 2142.0
    end_m: 2527.0
  - number: 4
    start_m: 2528.0
    end_m: 3031.0
  - number: 5
    start_m: 3032.0
    end_m: 6483.0
  - number: 6
    start_m: 6484.0
    end_m: 7725.0
irregularity:
  spectrum:
    name: german_high
    a_vertical_m_rad: 1.08e-06
    a_alignment_m_rad: 6.125e-07
    a_gauge_m_rad: 1.032e-07
    omega_c_rad_m: 0.8246
    omega_r_rad_m: 0.0206
    omega_s_rad_m: 0.438
  harmonics_per_decade: 87.0
  wavelength_min_m: 5.0
  wavelength_max_m: 1000.0
  spacing: log_jitter
  seed: 0
  lateral_rails: common
vehicle:
  name: manchester_coach
  geometry:
    bogie_pivot_half_spacing_m: 9.5
    wheelbase_half_m: 1.28
    wheel_radius_m: 0.46
    contact_half_distance_m: 0.75
    primary_lateral_half_spacing_m: 1.0
    secondary_lateral_half_spacing_m: 1.0
    carbody_cg_height_m: 1.8
    bogie_cg_height_m: 0.6
    axle_height_m: 0.46
    secondary_height_m: 0.8275
    traction_rod_height_m: 0.8275
  mass:
    carbody_kg: 32000.0
    bogie_kg: 2615.0
    wheelset_kg: 1813.0
  inertia:
    carbody_roll_kgm2: 56800.0
    carbody_pitch_kgm2: 1970000.0
    carbody_yaw_kgm2: 1970000.0
    bogie_roll_kgm2: 1722.0
    bogie_pitch_kgm2: 1476.0
    bogie_yaw_kgm2: 3067.0
    wheelset_roll_kgm2: 1120.0
    wheelset_yaw_kgm2: 1120.0
  primary:
    k_longitudinal_N_m: 31391000.0
    k_lateral_N_m: 3884000.0
    k_vertical_N_m: 1220000.0
    c_longitudinal_Ns_m: 15000.0
    c_lateral_Ns_m: 2000.0
    c_vertical_Ns_m: 4000.0
  secondary:
    k_longitudinal_N_m: 160000.0
    k_lateral_N_m: 160000.0
    k_vertical_N_m: 430000.0
    c_vertical_Ns_m: 20000.0
    c_lateral_Ns_m: 32000.0
    k_yaw_bending_Nm_rad: 10500.0
    anti_roll_bar_Nm_rad: 940000.0
  traction_rod:
    k_N_m: 5000000.0
    c_Ns_m: 25000.0
  bump_stop:
    gap_m: 0.025
    displacement_mm:
    - 25.0
    - 30.0
    - 35.0
    - 40.0
    - 45.0
    - 50.0
    - 55.0
    - 60.0
    - 65.0
    force_N:
    - 0.0
    - 600.0
    - 1760.0
    - 3730.0
    - 6870.0
    - 11580.0
    - 17170.0
    - 29200.0
    - 230000.0
  contact:
    conicity: 0.2
    friction_coefficient: 0.3
    flangeway_clearance_m: 0.008
    flange_stiffness_N_m: 18230000.0
    flange_damping_Ns_m: 0.0
    flange_blend_m: 0.001
    youngs_modulus_Pa: 210000000000.0
    poisson_ratio: 0.28
    shear_modulus_Pa: 82000000000.0
    semi_axis_a_ref_m: 0.0059
    semi_axis_b_ref_m: 0.0044
    reference_load_N: 54500.0
    kalker_c11: 4.55
    kalker_c22: 4.14
    kalker_c23: 1.86
    saturation: shen_hedrick_elkins
  gravity_m_s2: 9.81
  sensors:
    axlebox_1L_z:
      body: ws1
      point_m:
      - 0.0
      - 1.0
      - 0.46
      axis: z
      tags:
        kind: axlebox
        corner: 1L
    axlebox_1L_y:
      body: ws1
      point_m:
      - 0.0
      - 1.0
      - 0.46
      axis: 'y'
      tags:
        kind: axlebox
        corner: 1L
    axlebox_1R_z:
      body: ws1
      point_m:
      - 0.0
      - -1.0
      - 0.46
      axis: z
      tags:
        kind: axlebox
        corner: 1R
    axlebox_1R_y:
      body: ws1
      point_m:
      - 0.0
      - -1.0
      - 0.46
      axis: 'y'
      tags:
        kind: axlebox
        corner: 1R
    axlebox_2L_z:
      body: ws2
      point_m:
      - 0.0
      - 1.0
      - 0.46
      axis: z
      tags:
        kind: axlebox
        corner: 2L
    axlebox_2L_y:
      body: ws2
      point_m:
      - 0.0
      - 1.0
      - 0.46
      axis: 'y'
      tags:
        kind: axlebox
        corner: 2L
    axlebox_2R_z:
      body: ws2
      point_m:
      - 0.0
      - -1.0
      - 0.46
      axis: z
      tags:
        kind: axlebox
        corner: 2R
    axlebox_2R_y:
      body: ws2
      point_m:
      - 0.0
      - -1.0
      - 0.46
      axis: 'y'
      tags:
        kind: axlebox
        corner: 2R
    axlebox_3L_z:
      body: ws3
      point_m:
      - 0.0
      - 1.0
      - 0.46
      axis: z
      tags:
        kind: axlebox
        corner: 3L
    axlebox_3L_y:
      body: ws3
      point_m:
      - 0.0
      - 1.0
      - 0.46
      axis: 'y'
      tags:
        kind: axlebox
        corner: 3L
    axlebox_3R_z:
      body: ws3
      point_m:
      - 0.0
      - -1.0
      - 0.46
      axis: z
      tags:
        kind: axlebox
        corner: 3R
    axlebox_3R_y:
      body: ws3
      point_m:
      - 0.0
      - -1.0
      - 0.46
      axis: 'y'
      tags:
        kind: axlebox
        corner: 3R
    axlebox_4L_z:
      body: ws4
      point_m:
      - 0.0
      - 1.0
      - 0.46
      axis: z
      tags:
        kind: axlebox
        corner: 4L
    axlebox_4L_y:
      body: ws4
      point_m:
      - 0.0
      - 1.0
      - 0.46
      axis: 'y'
      tags:
        kind: axlebox
        corner: 4L
    axlebox_4R_z:
      body: ws4
      point_m:
      - 0.0
      - -1.0
      - 0.46
      axis: z
      tags:
        kind: axlebox
        corner: 4R
    axlebox_4R_y:
      body: ws4
      point_m:
      - 0.0
      - -1.0
      - 0.46
      axis: 'y'
      tags:
        kind: axlebox
        corner: 4R
    frame_1L_z:
      body: bogie1
      x_from: ws1
      point_m:
      - 0.0
      - 0.75
      - 0.6
      axis: z
      tags:
        kind: frame
        corner: 1L
    frame_1L_y:
      body: bogie1
      x_from: ws1
      point_m:
      - 0.0
      - 0.75
      - 0.6
      axis: 'y'
      tags:
        kind: frame
        corner: 1L
    frame_1R_z:
      body: bogie1
      x_from: ws1
      point_m:
      - 0.0
      - -0.75
      - 0.6
      axis: z
      tags:
        kind: frame
        corner: 1R
    frame_1R_y:
      body: bogie1
      x_from: ws1
      point_m:
      - 0.0
      - -0.75
      - 0.6
      axis: 'y'
      tags:
        kind: frame
        corner: 1R
    frame_2L_z:
      body: bogie1
      x_from: ws2
      point_m:
      - 0.0
      - 0.75
      - 0.6
      axis: z
      tags:
        kind: frame
        corner: 2L
    frame_2L_y:
      body: bogie1
      x_from: ws2
      point_m:
      - 0.0
      - 0.75
      - 0.6
      axis: 'y'
      tags:
        kind: frame
        corner: 2L
    frame_2R_z:
      body: bogie1
      x_from: ws2
      point_m:
      - 0.0
      - -0.75
      - 0.6
      axis: z
      tags:
        kind: frame
        corner: 2R
    frame_2R_y:
      body: bogie1
      x_from: ws2
      point_m:
      - 0.0
      - -0.75
      - 0.6
      axis: 'y'
      tags:
        kind: frame
        corner: 2R
    frame_3L_z:
      body: bogie2
      x_from: ws3
      point_m:
      - 0.0
      - 0.75
      - 0.6
      axis: z
      tags:
        kind: frame
        corner: 3L
    frame_3L_y:
      body: bogie2
      x_from: ws3
      point_m:
      - 0.0
      - 0.75
      - 0.6
      axis: 'y'
      tags:
        kind: frame
        corner: 3L
    frame_3R_z:
      body: bogie2
      x_from: ws3
      point_m:
      - 0.0
      - -0.75
      - 0.6
      axis: z
      tags:
        kind: frame
        corner: 3R
    frame_3R_y:
      body: bogie2
      x_from: ws3
      point_m:
      - 0.0
      - -0.75
      - 0.6
      axis: 'y'
      tags:
        kind: frame
        corner: 3R
    frame_4L_z:
      body: bogie2
      x_from: ws4
      point_m:
      - 0.0
      - 0.75
      - 0.6
      axis: z
      tags:
        kind: frame
        corner: 4L
    frame_4L_y:
      body: bogie2
      x_from: ws4
      point_m:
      - 0.0
      - 0.75
      - 0.6
      axis: 'y'
      tags:
        kind: frame
        corner: 4L
    frame_4R_z:
      body: bogie2
      x_from: ws4
      point_m:
      - 0.0
      - -0.75
      - 0.6
      axis: z
      tags:
        kind: frame
        corner: 4R
    frame_4R_y:
      body: bogie2
      x_from: ws4
      point_m:
      - 0.0
      - -0.75
      - 0.6
      axis: 'y'
      tags:
        kind: frame
        corner: 4R
    carbody_1_z:
      body: carbody
      x_from: bogie1
      point_m:
      - 0.0
      - 0.0
      - 1.2
      axis: z
      tags:
        kind: carbody
        bogie: '1'
    carbody_1_y:
      body: carbody
      x_from: bogie1
      point_m:
      - 0.0
      - 0.0
      - 1.2
      axis: 'y'
      tags:
        kind: carbody
        bogie: '1'
    carbody_2_z:
      body: carbody
      x_from: bogie2
      point_m:
      - 0.0
      - 0.0
      - 1.2
      axis: z
      tags:
        kind: carbody
        bogie: '2'
    carbody_2_y:
      body: carbody
      x_from: bogie2
      point_m:
      - 0.0
      - 0.0
      - 1.2
      axis: 'y'
      tags:
        kind: carbody
        bogie: '2'
scenarios:
  Sc1:
    category: 0
    faults: {}
    description: All dampers nominal
  Sc2:
    category: 0
    faults:
      1L: 0.75
    description: 1L - 75% c_nom
  Sc3:
    category: 1
    faults:
      1L: 0.5
    description: 1L - 50% c_nom
  Sc4:
    category: 2
    faults:
      1L: 0.1
    description: 1L - 10% c_nom
  Sc5:
    category: 0
    faults:
      1L: 0.75
      1R: 0.75
    description: 1L, 1R - 75% c_nom
  Sc6:
    category: 1
    faults:
      1L: 0.5
      1R: 0.5
    description: 1L, 1R - 50% c_nom
  Sc7:
    category: 3
    faults:
      1L: 0.1
      1R: 0.1
    description: 1L, 1R - 10% c_nom
  Sc8:
    category: 4
    description: 8 dampers degraded (arbitrary values of the study)
    faults:
      1L: 0.5
      1R: 0.75
      2L: 0.5
      2R: 0.1
      3L: 0.75
      3R: 0.5
      4L: 0.1
      4R: 0.1
simulate:
  campaign: study
  scenarios: null
  speeds_kmh:
  - 100
  - 160
  speed_sampling: null
  seeds:
  - 0
  fs_hz: 200.0
  substeps: 5
  integrator: etd3_pec
  s_start_m: 0.0
  s_end_m: null
  sensor_noise: null
  payload_kg: 0.0
  payload_variation: null
  n_jobs: 2
  overwrite: false
  contact_outputs: true
  irregularity:
    harmonics_per_decade: null
    wavelength_min_m: null
    wavelength_max_m: null
    spacing: null
    lateral_rails: null
features:
  kind: psd
  version: study-v2
  campaign: study
  sections: null
  bins:
    width_hz: 0.22
    count: 91
  welch:
    window: hann
    segment_s: 10.0
    overlap: 0.5
    detrend: linear
  normalisation: per_channel_max
  windows:
    length_m: null
    overlap: 0.5
  min_record_s: 2.0
split:
  train:
    sections:
    - 1
    - 2
    - 3
    - 4
  val:
    sections:
    - 6
  test:
    sections:
    - 5
model:
  _target_: damperml.ml.models.TorchClassifier
  name: mlp1
  localisation_weight: 0.0
  net:
    _target_: damperml.ml.models.MLP
    _partial_: true
    hidden:
    - 1638
    activation: ReLU
    dropout: 0.0
    init: glorot_uniform
    standardise: false
  optimiser:
    _target_: torch.optim.SGD
    _partial_: true
    lr: 0.01
    weight_decay: 0.0
  loss:
    _target_: damperml.ml.models.CostSensitiveLoss
    cost_weight: 0.0
    underest: 5.0
    overest: 1.0
    scale_with_distance: true
recipe:
  name: study
  hidden:
    mlp1:
    - 1638
    mlp2:
    - 1638
    - 410
    mlp3:
    - 1638
    - 410
    - 68
  dropout: 0.0
  standardise: false
  optimiser:
    target: torch.optim.SGD
    lr: 0.01
    weight_decay: 0.0
  cost_weight: 0.0
  localisation_weight: 0.0
trainer:
  epochs: 1000
  batch_size: 32
  early_stopping_patience: null
  monitor: val_loss
  min_delta: 0.0
  restore_best: false
  device: auto
  progress: true
scoring:
  cost:
    underest: 5.0
    overest: 1.0
    scale_with_distance: true
  scenario_method: vote
  by_speed: auto
  multi_section:
    method: mean_proba
    group_by:
    - run_id
tracking:
  uri: sqlite:///./mlflow.db
  artifact_location: ./mlartifacts
  experiment_name: damperml
  run_name: mlp1
  log_model: true
  registered_model_name: damperml-mlp1
  registered_model_alias: null
  metrics_flush_every: 25
evaluate:
  model_uri: null
  data: auto
  subset: all
  output_dir: null
  log_to_mlflow: true
coach_observer:
  campaign: study
  sections:
  - 5
  hypotheses: scenarios
  mlflow:
    log: true
    run_name: coach_observer-kf_bank
  output_dir: null
  bank:
    _target_: damperml.diagnosis.kalman_bank.KalmanFilterBank
    _convert_: all
    decision: log_likelihood
    reference: null
    noise_scales:
    - 0.0625
    - 0.25
    - 1.0
    - 4.0
    - 16.0
    - 64.0
    payload_kg:
    - 0.0
    - 2000.0
    - 4000.0
    parameter_factors: null
    refine: true
    nuisance_share: 0.5
    sensor_noise:
      method: psd_floor
      band_start_factor: 1.3
      band_end_fraction: 0.9
      min_band_hz: 10.0
      segment_s: 2.56
      no_band: likelihood
      levels_ms2:
      - 0.005
      - 0.01
      - 0.02
      - 0.04
      - 0.08
      - 0.16
      - 0.32
    window_m: 100.0
    aggregate: paired
    trim: 0.2
    burn_in_s: 3.0
    lead_s: 20.0
    curving: true
    curving_step_ms2: 0.05
    innovations: modal
    model_options:
      spectrum:
        _target_: damperml.sim.irregularity.GermanSpectrum.from_config
        cfg:
          name: german_high
          a_vertical_m_rad: 1.08e-06
          a_alignment_m_rad: 6.125e-07
          a_gauge_m_rad: 1.032e-07
          omega_c_rad_m: 0.8246
          omega_r_rad_m: 0.0206
          omega_s_rad_m: 0.438
      dofs: null
      channels: null
      wavelength_min_m: null
      lowpass_order: 6
      lateral_lowpass_order: 2
      model_error_acc: 0.001
      model_error_rot: 0.001
      sensor_noise_ms2: 0.002
      lateral_bias_rate: 0.01
