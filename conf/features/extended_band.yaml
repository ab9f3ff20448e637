# The extended protocol's best features so far (docs/results.md): the channels keep their
# levels relative to each other (matrix_max, so left/right and leading/trailing ratios survive)
# and ten 1.98 Hz bands instead of 91 x 0.22 Hz bins (each input averages 99 PSD samples).
defaults:
  - extended
  - _self_
version: extended-band-v2
normalisation: matrix_max
bins:
  width_hz: 1.98
  count: 10
