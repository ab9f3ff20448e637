# PSD features of the damper study (section 7.1): Welch PSD of the 36 channels, 0-20.02 Hz in
# 91 bins of 0.22 Hz (bin height = mean of the PSD samples in it), one matrix per run and
# track section, every channel scaled to its maximum. See docs/features.md for the choices.
kind: psd                  # psd (the study's) | log_psd | transmissibility
version: study-v2          # dataset directory: ${paths.features_dir}/<version>/ (v1: the runs
                           # of etd2 at 8 substeps, before the study switched to etd3_pec at 5)
campaign: study            # reads ${paths.raw_dir}/<campaign>/*.npz
sections: null             # null = every section listed in each run's meta, else e.g. [1, 5]
bins:                      # the frequency axis of every kind: PSD bins or transmissibility bands
  width_hz: 0.22
  count: 91                # 91 x 0.22 Hz = 20.02 Hz
welch:
  window: hann
  segment_s: 10.0          # true resolution 0.1 Hz; shorter records: one segment = the record
  overlap: 0.5
  detrend: linear          # per segment; removes the quasi-static curving ramp
normalisation: per_channel_max   # kind psd: the study's; or matrix_max, log10_standardised, none
windows:
  length_m: null           # null = one window per section (the study)
  overlap: 0.5
min_record_s: 2.0          # windows with less data are skipped (logged)
