# Model-based damper fault detection on the coach (damperml.diagnosis.kalman_bank, docs/coach_observer.md):
# a bank of steady-state Kalman filters, one per fault hypothesis, on the linear model of the
# carbody and bogie frames driven by the wheelsets, whose motion (the rails, the lateral
# excursions) is unknown input modelled as shaped noise from the German spectrum.
campaign: ${simulate.campaign}   # runs read from ${paths.raw_dir}/<campaign>/*.npz
sections: [5]                     # track sections assessed (the study's test section)
hypotheses: scenarios             # one filter per scenario of the `scenarios` group, or a mapping
                                  # {name: {faults: {1L: 0.1}, category: 2}}
mlflow:
  log: true                       # log the scoring as a run of tracking.experiment_name
  run_name: coach_observer-kf_bank
output_dir: null                  # null: the Hydra job's output directory
# The bank: hydra.utils.instantiate(cfg.coach_observer.bank, coach, scenarios). The coach and the
# Scenario objects are runtime arguments, passed positionally: Hydra passes positional arguments
# through as they are (keyword arguments that are dataclasses would arrive as dicts).
bank:
  _target_: damperml.diagnosis.kalman_bank.KalmanFilterBank
  _convert_: all
  decision: log_likelihood        # log_likelihood (highest) | nis (smallest normalised innovations)
  reference: null                 # hypothesis the nuisances are estimated under (null: the first, Sc1)
  # What the bank cannot know, estimated per record: each nuisance in this order by
  # maximum likelihood under `reference`: a hill climb over its candidates (from the factor
  # nearest 1, the middle payload), then (refine) the parabola's vertex through the best one
  # and its neighbours.
  noise_scales: [0.0625, 0.25, 1.0, 4.0, 16.0, 64.0]  # factors on model_error_* (refined in log scale)
  payload_kg: [0.0, 2000.0, 4000.0]  # extra carbody mass [kg], as simulate's payload
                                  # (on the grid: each new value re-discretises every model)
  parameter_factors: null         # or {vehicle key: factors}, e.g. {primary.k_vertical_N_m: [0.9, 1.0, 1.1]}
  refine: true
  nuisance_share: 0.5             # the nuisances from the central half of the scored windows
  sensor_noise:                   # per channel from the PSD floor above the excitation band
    method: psd_floor             # psd_floor | fixed (model_options.sensor_noise_ms2 alone)
    band_start_factor: 1.3        # band from 1.3 V / wavelength_min_m ...
    band_end_fraction: 0.9        # ... to 0.9 of the Nyquist frequency
    min_band_hz: 10.0             # a narrower band (0.5 m at 120 km/h: 87-90 Hz) leaves no floor:
    segment_s: 2.56               # Welch segments [s]
    no_band: likelihood           #   then one level for every channel by likelihood | floor (alone)
    levels_ms2: [0.005, 0.01, 0.02, 0.04, 0.08, 0.16, 0.32]   # its candidates [m/s^2]
  window_m: 100.0                 # the section is scored in windows of this length [m] (null: one)
  aggregate: paired               # paired | trimmed | median | sum of the window log-likelihoods
  trim: 0.2                       #   (paired, trimmed, median: robust to local events)
  burn_in_s: 3.0                  # filter start transient left out of the likelihood [s]
  lead_s: 20.0                    # filters start this long before the scored samples (null: record start)
  curving: true                   # linearise about the curve's quasi-static state (bump stops), with
  curving_step_ms2: 0.05          #   the lateral acceleration read from the carbody accelerometers
  innovations: modal              # modal (eigen-coordinates) | loop (state-space reference)
  model_options:                  # keyword arguments of diagnosis.coach_filter_model.coach_filter_model
    spectrum:                     # the track class is known: the irregularity group's spectrum
      _target_: damperml.sim.irregularity.GermanSpectrum.from_config
      cfg: ${irregularity.spectrum}
    dofs: null                    # null: carbody + bogie frames, 6 DOF each (BODY_MODEL_DOFS)
    channels: null                # null: 18 vertical + 8 axlebox lateral channels (MODEL_CHANNELS)
    wavelength_min_m: null        # shortest irregularity wavelength [m]; null: the run's (meta)
    lowpass_order: 6              # Butterworth order of the rails' vertical cut at that wavelength
    lateral_lowpass_order: 2      # ... of the wheelsets' lateral filters (not band-limited: gentle)
    model_error_acc: 0.001        # white acceleration noise on each translational DOF [m/s^2/sqrt(Hz)]
    model_error_rot: 0.001        # the same on rotations [rad/s^2/sqrt(Hz)]
    sensor_noise_ms2: 0.002       # floor of the estimated sensor noise std, every channel [m/s^2]
    lateral_bias_rate: 0.01       # random walk of the axlebox lateral bias (curving) [m/s^2/sqrt(s)]
