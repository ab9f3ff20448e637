# Pipeline simulate -> features -> train -> evaluate (issue 4 section 3, issue 5 section 6).
#
# Parameters: with Hydra composition enabled (.dvc/config: hydra.enabled, config_dir conf,
# config_name config), `dvc exp run` composes conf/config.yaml plus any `-S` overrides into
# params.yaml before running. Every stage runs its Hydra app ON params.yaml
# (`--config-dir=. --config-name=params`), so an override such as
#   dvc exp run -S 'features.normalisation=log10_standardised' -S 'features.version=study-log-v1'
#   dvc exp run -S 'experiment=extended'            # a whole experiment (config groups)
# reaches the apps, and `params:` below makes DVC re-run exactly the stages whose values
# changed. params.yaml is committed, so `dvc repro` works from a fresh clone; after editing
# conf/ recompose it (`dvc exp run`, or the command in docs/features.md; tests/test_dvc.py
# fails when it is stale).
#
# Data outputs are versioned directories named by the config (`${...}` is read from
# params.yaml) and `persist: true`: DVC does not delete them before a run, so the apps' own
# rule applies (a dataset version with different content is an error: new data gets a new
# version name). Training and evaluation runs accumulate in the MLflow store
# (sqlite:///<repo>/mlflow.db, not tracked by DVC, append-only like the data versions); DVC
# tracks their small report files under reports/ (rewritten by every run, kept in git:
# `dvc metrics show`).
#
# Hydra's run directory: params.yaml holds no `hydra` group (conf/hydra/default.yaml is for the
# apps run on conf/), so the data stages use Hydra's default outputs/<date>/<time>; train and
# evaluate set hydra.run.dir=reports/<stage>/<model>, where their report files go.
#
# train/evaluate: one stage per model of the study (Tab. 7-9): `train@mlp1` ... Each trains
# the model group conf/model/<model>.yaml on top of params.yaml (`hydra.searchpath` adds conf/
# so `+model=<model>` is a config group; it merges after params.yaml's own `model`, which it
# replaces), with the split, trainer, scoring and dataset of params.yaml. Hence `-S model=...`
# and `-S model.<key>=...` do not reach them: another model is a conf/model file added to
# study_models. `evaluate@<model>` scores the version its train stage registered
# (models:/damperml-<model>@dvc, the alias the train stage moves to its version) on the dataset.
#
# Retraining on a new campaign (README "Retraining on new simulated data"):
#   dvc exp run -S experiment=retrain_new_faults [-S 'simulate.seeds=[...]' ...]
# runs simulate, features, train@ and evaluate@ on it; registering the challenger, scoring
# @champion and @challenger and promoting are `python -m damperml.tracking` / damperml-evaluate
# commands (the aliases live in the MLflow registry, not in DVC's outputs).
vars:
  - study_models: [mlp1, mlp2, mlp3]

stages:
  simulate:
    cmd: damperml-simulate --config-dir=. --config-name=params
    deps:
      - src/damperml/sim
      - src/damperml/scenarios.py
      - src/damperml/channels.py
      - src/damperml/io.py
      - src/damperml/runs.py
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
      - src/damperml/ml/features.py
      - src/damperml/ml/transmissibility.py
      - src/damperml/ml/datasets.py
      - src/damperml/runs.py
      - src/damperml/channels.py
      - src/damperml/apps/features.py
      # every campaign: features.campaign is a name or a list (experiment=diagnosis,
      # retrain_new_faults), and DVC cannot interpolate a list into a path
      - data/raw
    params:
      - features
    outs:
      - data/features/${features.version}:
          persist: true
  train:
    foreach: ${study_models}
    do:
      cmd: >-
        damperml-train --config-dir=. --config-name=params
        'hydra.searchpath=[file://conf]' +model=${item}
        tracking.run_name=${item} tracking.registered_model_name=damperml-${item}
        tracking.registered_model_alias=dvc
        hydra.run.dir=reports/train/${item}
      deps:
        - src/damperml/ml/models.py
        - src/damperml/scoring.py
        - src/damperml/tracking
        - src/damperml/ml/datasets.py
        - src/damperml/scenarios.py
        - src/damperml/apps/train.py
        - conf/model
        - data/features/${features.version}
      params:
        - seed
        - features.version
        - split
        - trainer
        - scoring
        - tracking
      metrics:
        - reports/train/${item}/test_metrics.json:
            cache: false
      outs:
        - reports/train/${item}/test_table.md:
            cache: false
  evaluate:
    foreach: ${study_models}
    do:
      cmd: >-
        damperml-evaluate --config-dir=. --config-name=params
        evaluate.model_uri=models:/damperml-${item}@dvc
        evaluate.output_dir=reports/evaluate/${item}
        hydra.run.dir=reports/evaluate/${item}
      deps:
        - src/damperml/ml/models.py
        - src/damperml/scoring.py
        - src/damperml/tracking
        - src/damperml/ml/datasets.py
        - src/damperml/apps/evaluate.py
        - reports/train/${item}/test_metrics.json
        - data/features/${features.version}
      params:
        - seed
        - features.version
        - split
        - scoring
        - tracking
        - evaluate
      metrics:
        - reports/evaluate/${item}/evaluation_metrics.json:
            cache: false
      outs:
        - reports/evaluate/${item}/evaluation_table.md:
            cache: false
