# Extended protocol (issue 4): several 500 m windows per track section with 50 % overlap
# (section 2, 280 m, stays one window) from the `extended` simulation campaign.
defaults:
  - study
  - _self_
version: extended-v1
campaign: extended
windows:
  length_m: 500.0
  overlap: 0.5
