# Pipeline simulate -> features (issue 4, section 3); the train/evaluate stages come after.
#
# Parameters: with Hydra composition enabled (.dvc/config: hydra.enabled, config_dir conf,
# config_name config), `dvc exp run` composes conf/config.yaml plus any `-S` overrides into
# params.yaml before running. Every stage runs its Hydra app ON params.yaml
# (`--config-dir=. --config-name=params`), so an override such as
#   dvc exp run -S 'features.normalisation=log10_standardised' -S 'features.version=study-log-v1'
# reaches the app, and `params:` below makes DVC re-run exactly the stages whose values
# changed. params.yaml is committed, so `dvc repro` works from a fresh clone; after editing
# conf/ recompose it with `dvc exp run` (see docs/features.md).
#
# Outputs are versioned directories named by the config (`${...}` is read from params.yaml)
# and `persist: true`: DVC does not delete them before a run, so the apps' own rule applies
# (a dataset version with different content is an error: new data gets a new version name).
stages:
  simulate:
    cmd: damperml-simulate --config-dir=. --config-name=params
    deps:
      - src/damperml/track.py
      - src/damperml/vehicle.py
      - src/damperml/contact.py
      - src/damperml/simulation.py
      - src/damperml/scenarios.py
      - src/damperml/channels.py
      - src/damperml/data.py
      - src/damperml/apps/simulate.py
    params:
      - seed
      - track
      - irregularity
      - vehicle
      - scenarios
      - simulate
    outs:
      - data/raw/${simulate.campaign}:
          persist: true
  features:
    cmd: damperml-features --config-dir=. --config-name=params
    deps:
      - src/damperml/features.py
      - src/damperml/data.py
      - src/damperml/channels.py
      - src/damperml/apps/features.py
      - data/raw/${features.campaign}
    params:
      - features
    outs:
      - data/features/${features.version}:
          persist: true
