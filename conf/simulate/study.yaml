# The study's dataset (section 6.2): Sc1-Sc8 at 100 and 160 km/h over the whole track,
# one irregularity realisation per seed, shared by every scenario and speed of that seed.
campaign: study            # runs go to ${paths.raw_dir}/<campaign>/
scenarios: null            # null = every scenario of the `scenarios` group, else a list of names
speeds_kmh: [100, 160]
speed_sampling: null       # or {range_kmh: [lo, hi], per_seed: n}: speeds drawn per seed
seeds: [0]
fs_hz: 200.0               # output sampling rate [Hz]
s_start_m: 0.0
s_end_m: null              # null = whole track
sensor_noise: null         # or {std_ms2: 0.05}: white noise on every channel [m/s^2]
payload_variation: null    # or {max_fraction: 0.1}: carbody mass scaled by U[1-f, 1+f] per run
n_jobs: 2                  # worker processes; one batch = all scenarios of one (seed, speed)
overwrite: false           # a run file whose inputs changed is an error unless true
