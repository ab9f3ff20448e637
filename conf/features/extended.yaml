# Extended protocol: several 500 m windows per track section with 50 % overlap
# (section 2, 280 m, stays one window) from the `extended` simulation campaign.
defaults:
  - study
  - _self_
version: extended-v2            # v1: seeds 0-10 only (D2 added 11-20 to the campaign)
campaign: extended
windows:
  length_m: 500.0
  overlap: 0.5
