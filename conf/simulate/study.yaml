# The study's dataset (section 6.2): Sc1-Sc8 at 100 and 160 km/h over the whole track,
# one irregularity realisation per seed, shared by every scenario and speed of that seed.
campaign: study            # runs go to ${paths.raw_dir}/<campaign>/
scenarios: null            # null = every scenario of the `scenarios` group, else a list of names
speeds_kmh: [100, 160]
speed_sampling: null       # or {range_kmh: [lo, hi], per_seed: n}: speeds drawn per seed
seeds: [0]
fs_hz: 200.0               # output sampling rate [Hz]
substeps: 5                # integrator steps per output sample (docs/vehicle.md: accuracy)
integrator: etd3_pec       # etd2 | etd3 | etd3_pec. etd3_pec at 5 substeps: more accurate than
                           # etd2 at 8 for 0.4x its contact
                           # evaluations (docs/vehicle.md, "Integrator")
s_start_m: 0.0
s_end_m: null              # null = whole track
sensor_noise: null         # or {std_ms2: 0.05}: white noise on every channel [m/s^2]
payload_kg: 0.0            # extra carbody mass [kg] on top of the empty benchmark coach
payload_variation: null    # or {max_kg: 4000}: payload_kg + U[0, max_kg] per (seed, speed)
n_jobs: 2                  # worker processes; one batch = all scenarios of one (seed, speed)
overwrite: false           # a run file whose inputs changed is an error; true re-simulates every run
contact_outputs: true      # false: accelerations only, no per-wheel contact forces (a third of the
                           # file, 17 of 46 MB at 100 km/h; the features and the bank read nothing else)
# The campaign's excitation: these keys replace the irregularity group's, null keeps the group's
# value (the study: 5-1000 m, 87 harmonics per decade). simulate=extended sets 1 m.
irregularity:
  harmonics_per_decade: null
  wavelength_min_m: null
  wavelength_max_m: null
  spacing: null
  lateral_rails: null
