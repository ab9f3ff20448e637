# Axlebox-to-frame transmissibility (damperml.ml.transmissibility): per corner the H1
# estimate |P_xy| / P_xx from axlebox_<w>_<d> to frame_<w>_<d> (d = z vertical, y lateral),
# its coherence, and log10 ratios left/right per wheelset and leading/trailing bogie: 20 bands
# of 1 Hz over 0-20 Hz x 42 columns (H_z_1L .. H_y_4R, coh_z_1L .. coh_y_4R, lr_z_ws1 ..
# lr_y_ws4, lt_z, lt_y). The features describe the suspension's path, not the track's level.
# 2 s Welch segments (0.5 Hz resolution), measured to work well with 1 Hz bands. 500 m windows
# of the extended campaign; another campaign: features.campaign=<name> features.version=<new>.
defaults:
  - extended
  - _self_
kind: transmissibility
version: extended-transmissibility-v1
bins:                      # the bands [width_hz i, width_hz (i + 1)), i = 0 .. count - 1
  width_hz: 1.0
  count: 20
welch:
  window: hann
  segment_s: 2.0           # fixed segments (not stretched): 0.5 Hz resolution
  overlap: 0.5
  detrend: linear          # per segment; removes the quasi-static curving ramp
normalisation: none        # the transmissibility is dimensionless already
transmissibility:
  coherence: true          # 16 columns coh_<d>_<w>
  ratios: true             # 8 + 2 columns lr_<d>_ws<k>, lt_<d>
min_record_s: 3.0          # two 2 s segments at 50 % overlap; one gives a coherence of 1
