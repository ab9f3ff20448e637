# Log-level PSD: the study's Welch PSD of the 36 channels in 91 bins of 0.22 Hz, in
# physical units, then log10 of each bin relative to the matrix maximum, floored at 1e-8
# (-80 dB). Unlike the study's per-channel maximum it keeps the channels' relative levels
# (left/right, leading/trailing, frame/axlebox), where a damper fault shows, and its values
# (-8 to 0) suit every model, torch included. 500 m windows of the extended campaign; another
# campaign: features.campaign=<name> features.version=<new name>.
defaults:
  - extended
  - _self_
kind: log_psd
version: extended-log-psd-v1
normalisation: none        # log_psd sets its own reference below
log_psd:
  floor: 1.0e-8            # relative level counted as this where lower (dead channel, empty bin)
  reference: matrix_max    # matrix_max: invariant to a common scale (track, payload); or none
