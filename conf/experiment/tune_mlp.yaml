# @package _global_
# Hyper-parameter search with Hydra's Optuna sweeper over the model and
# trainer groups of the diagnosis protocol (experiment=diagnosis). Each trial is one training
# job, hence an MLflow child run of the sweep's parent run (damperml.tracking.MLflowSweepCallback);
# the objective is what damperml-train returns, the final validation accuracy (the test subset
# makes no choice). At the end damperml.tuning.WriteBestExperiment writes the best trial as
# <sweep dir>/experiment/tune_mlp_best.yaml (README "Cluster"):
#   damperml-train -m experiment=tune_mlp                          # 20 trials, one at a time
#   damperml-train -m experiment=tune_mlp hydra.sweeper.n_trials=40 hydra.sweeper.n_jobs=4 \
#       hydra/launcher=submitit_slurm                              # 4 trials per batch on SLURM
#   damperml-train 'hydra.searchpath=[file://<sweep dir>]' experiment=tune_mlp_best
defaults:
  - diagnosis
  - override /hydra/sweeper: optuna
  - _self_

hydra:
  sweeper:
    direction: maximize
    study_name: tune_mlp
    storage: null            # in memory; a database URL (sqlite:///optuna.db) to resume a study
    n_trials: 20
    n_jobs: 1                # trials per batch given to the launcher
    sampler:
      seed: ${seed}
    params:
      model: choice(mlp1, mlp2, mlp3)
      recipe.optimiser.lr: tag(log, interval(1e-4, 1e-2))
      recipe.dropout: interval(0.0, 0.5)
      trainer.batch_size: choice(64, 128, 256)
  callbacks:
    best_experiment:
      _target_: damperml.tuning.WriteBestExperiment
      name: tune_mlp_best
      base: diagnosis

tracking:
  experiment_name: damperml-tune-mlp
